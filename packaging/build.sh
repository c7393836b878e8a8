#!/usr/bin/env bash
# Build the desktop bundle of DiffGI Studio (PyInstaller, one folder) into dist/diffgi-studio/, check it with
# --self-test, and add the Linux desktop entry and icon beside it.
#   bash packaging/build.sh            # bundle + self-test
#   bash packaging/build.sh --wheel    # also the wheel and sdist (dist/*.whl, dist/*.tar.gz)
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install -q "pyinstaller>=6.10" build
if [ "${1:-}" = "--wheel" ]; then
    python -m build --outdir dist .
fi
python -m PyInstaller --noconfirm --distpath dist --workpath build/pyinstaller packaging/diffgi-studio.spec
cp packaging/diffgi-studio.desktop resources/icons/diffgi-studio.png dist/diffgi-studio/
QT_QPA_PLATFORM=offscreen dist/diffgi-studio/diffgi-studio --self-test
if command -v xvfb-run > /dev/null; then  # the window itself: open the tee, drape it, save a screenshot, quit
    xvfb-run -a dist/diffgi-studio/diffgi-studio resources/examples/patterns/tee.json \
        --screenshot build/bundle-window.png --quit
    echo "bundle window: build/bundle-window.png"
fi
echo "bundle: dist/diffgi-studio/ (run dist/diffgi-studio/diffgi-studio; install the .desktop entry with" \
     "desktop-file-install --dir ~/.local/share/applications dist/diffgi-studio/diffgi-studio.desktop)"
