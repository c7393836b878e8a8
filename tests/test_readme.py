"""The README's Python snippets write under ``out/`` (git-ignored), never into tracked folders."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from helpers import REPO

SNIPPETS = re.findall(r"```python\n(.*?)```", (REPO / "README.md").read_text(), flags=re.S)


def test_the_geometry_image_snippet_runs_and_writes_only_under_out(tmp_path):
    (code,) = [s for s in SNIPPETS if "GeometryImage.load" in s]
    os.symlink(REPO / "resources", tmp_path / "resources")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    made = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file()
                  and not p.is_relative_to(tmp_path / "resources"))
    assert made == ["out/skirt.exr"]


def test_no_snippet_writes_outside_out():
    written = [m for s in SNIPPETS for m in re.findall(r"\.(?:save|write\w*)\(\s*\"([^\"]+)\"", s)]
    assert written and all(p.startswith("out/") for p in written), written
    assert "/out/" in (REPO / ".gitignore").read_text().split()
