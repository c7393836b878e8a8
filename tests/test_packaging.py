"""The wheel carries resources/: installed into a fresh virtual environment, ``diffgi drape`` works with the
shipped default weights and example patterns, from any folder."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import pytest
from helpers import REPO

pytest.importorskip("build")


def _site_dirs() -> list[str]:
    """The running interpreter's site-packages folders (its own, its base's, the user's), in import order."""
    import site
    import sysconfig

    dirs = [sysconfig.get_paths()[k] for k in ("purelib", "platlib")] + list(site.getsitepackages())
    if site.ENABLE_USER_SITE and site.getusersitepackages():
        dirs.append(site.getusersitepackages())
    return list(dict.fromkeys(d for d in dirs if d in sys.path and os.path.isdir(d)))


def _borrowing_venv(venv) -> None:
    """A new venv that sees the running interpreter's packages after its own, through a ``.pth`` file.

    ``venv --system-site-packages`` would borrow the *base* interpreter's packages, which inside a venv are not the
    ones the tests run with. Plain path lines in a ``.pth`` file add the folders without running their own ``.pth``
    files, so the running interpreter's editable install of diffgi stays out of the new venv.
    """
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    own = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                         capture_output=True, text=True, check=True).stdout.strip()
    with open(os.path.join(own, "_borrowed_site.pth"), "w") as f:
        f.write("\n".join(_site_dirs()) + "\n")


def test_a_borrowing_venv_sees_the_running_interpreters_packages_but_not_diffgi(tmp_path):
    venv = tmp_path / "venv"
    _borrowing_venv(venv)
    r = subprocess.run([str(venv / "bin" / "python"), "-c",
                        "import importlib.util as u, numpy; print(numpy.__file__); print(u.find_spec('diffgi'))"],
                       capture_output=True, text=True, cwd=tmp_path, env=_clean_env())
    numpy_file, diffgi_spec = r.stdout.split("\n")[:2]
    import numpy

    assert numpy_file == numpy.__file__ and diffgi_spec == "None", r.stdout + r.stderr


def _clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DIFFGI_RESOURCES", "VIRTUAL_ENV")}


@pytest.mark.slow
def test_the_wheel_installs_and_drapes_with_the_shipped_weights(tmp_path):
    dist = tmp_path / "dist"
    r = subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--skip-dependency-check",
                        "--outdir", str(dist), str(REPO)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    wheel = next(dist.glob("diffgi-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for part in ("resources/weights/vae/model.safetensors", "resources/weights/drape/pipeline.json",
                 "resources/weights/label/generator/model.safetensors", "resources/examples/patterns/tee.json",
                 "resources/weights/image/generator/model.safetensors", "resources/weights/image/panels.json",
                 "resources/weights/label/regions.safetensors", "resources/weights/image/regions.safetensors",
                 "resources/examples/images/dress_normals.png",
                 "resources/body/default_body.obj", "resources/body/mean_all.npz",
                 "applications/diffgi-studio.desktop"):
        assert any(n.endswith(part) for n in names), part
    # a fresh environment that borrows the heavy dependencies (torch, Qt...) of the interpreter running the tests,
    # whatever it is (a system Python, a venv, a conda environment), but not diffgi itself
    venv = tmp_path / "venv"
    _borrowing_venv(venv)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True,
                   timeout=300)
    env = _clean_env()
    where = subprocess.run([str(py), "-c", "import diffgi, diffgi.paths as p; print(diffgi.__file__); "
                            "print(p.resources_dir())"], capture_output=True, text=True, cwd=tmp_path, env=env)
    module, resources = where.stdout.split()
    assert module.startswith(str(venv)) and resources.startswith(str(venv)), where.stdout
    example = os.path.join(resources, "examples", "patterns", "skirt.json")
    r = subprocess.run([str(venv / "bin" / "diffgi"), "drape", example, "skirt.obj"], capture_output=True, text=True,
                       cwd=tmp_path, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "skirt.obj").read_text().count("\ng ") == 2
    image = os.path.join(resources, "examples", "images", "dress_normals.png")
    r = subprocess.run([str(venv / "bin" / "diffgi"), "generate", "--image", image, "dress.obj"], capture_output=True,
                       text=True, cwd=tmp_path, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "\ng " in (tmp_path / "dress.obj").read_text()


def test_the_pins_lie_within_the_bounds_of_pyproject():
    """A plain ``pip install`` of the project may pick the pinned versions: every pin satisfies the bounds."""
    import tomllib

    from fingerprints import pinned_versions
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"]]
    reqs += [Requirement(r) for extra in project["optional-dependencies"].values() for r in extra]
    pins = {canonicalize_name(k): v for k, v in pinned_versions().items()}
    for req in reqs:
        name = canonicalize_name(req.name)
        assert name in pins, f"constraints.txt pins no version of {req.name}"
        assert req.specifier.contains(pins[name], prereleases=True), f"{req.name}=={pins[name]} is outside {req}"
    for geometry in ("manifold3d", "triangle", "shapely", "xatlas", "trimesh", "numpy", "scipy", "openimageio",
                     "warp-lang", "diffusers", "transformers", "pyside6-essentials", "vtk", "pyvista"):
        req = next(r for r in reqs if canonicalize_name(r.name) == geometry)
        assert any(s.operator in ("<", "<=", "==") for s in req.specifier), f"{req} has no upper bound"
