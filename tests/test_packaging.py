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
                 "resources/body/default_body.obj", "applications/diffgi-studio.desktop"):
        assert any(n.endswith(part) for n in names), part
    # a fresh environment that borrows the heavy dependencies (torch, Qt...) but not diffgi itself
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True,
                   timeout=300)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DIFFGI_RESOURCES")}
    where = subprocess.run([str(py), "-c", "import diffgi, diffgi.paths as p; print(diffgi.__file__); "
                            "print(p.resources_dir())"], capture_output=True, text=True, cwd=tmp_path, env=env)
    module, resources = where.stdout.split()
    assert module.startswith(str(venv)) and resources.startswith(str(venv)), where.stdout
    example = os.path.join(resources, "examples", "patterns", "skirt.json")
    r = subprocess.run([str(venv / "bin" / "diffgi"), "drape", example, "skirt.obj"], capture_output=True, text=True,
                       cwd=tmp_path, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "skirt.obj").read_text().count("\ng ") == 2
