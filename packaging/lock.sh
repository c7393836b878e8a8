#!/usr/bin/env bash
# Re-pin constraints.txt: resolve the project with every extra in a new, empty venv and write what it installed.
#   bash packaging/lock.sh                      # newest versions pyproject.toml's bounds allow
#   bash packaging/lock.sh "manifold3d==3.5.5"  # with extra requirements (e.g. to hold one library back)
# Then run `python tests/fingerprints.py --write` under the new pins, remake what a changed fingerprint names
# (the shipped mannequin, data, weights) and run the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="$(mktemp -d)/venv"
python -m venv "$venv"
"$venv/bin/python" -m pip install -q torch==2.13.0
"$venv/bin/python" -m pip install -q -e ".[app,training,physics,dev]" "$@"
# the libraries whose output shapes geometry, data or weights come first
shaping="manifold3d triangle shapely xatlas trimesh pykdtree newton warp-lang numpy scipy OpenImageIO torch \
safetensors diffusers transformers ezdxf PySide6_Essentials shiboken6 vtk pyvista pyvistaqt"
freeze="$("$venv/bin/python" -m pip freeze --exclude-editable | sed 's/+cpu$//')"
tmp="constraints.txt.tmp"
{
    echo "# Every package of the tested environment, at the versions that pass (made by packaging/lock.sh)."
    echo "# Use it for every install:  pip install -c constraints.txt -e \".[app]\""
    echo "# A changed output of a geometry library fails tests/test_fingerprints.py."
    echo
    echo "# geometry, data and weights"
    for name in $shaping; do grep -i "^${name}==" <<< "$freeze"; done
    echo
    echo "# everything else"
    grep -viE "^($(tr ' ' '|' <<< "$shaping"))==" <<< "$freeze"
} > "$tmp"
mv "$tmp" constraints.txt
rm -rf "$(dirname "$venv")"
echo "constraints.txt: $(grep -c '==' constraints.txt) pins"
