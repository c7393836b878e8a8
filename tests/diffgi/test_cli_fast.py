"""The command line answers bad input before it imports torch or loads weights; long stages show a line."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest
from helpers import REPO

from diffgi import cli
from diffgi.garment import templates
from diffgi.garment.io.native import save_pattern

TEE = REPO / "resources" / "examples" / "patterns" / "tee.json"

# Runs the command line in a fresh interpreter and prints, as its last line, the exit code and whether torch,
# SciPy or the pipelines were imported.
PROBE = """
import json, sys
from diffgi.cli import main
try:
    rc = main(sys.argv[1:])
except SystemExit as exc:
    rc = exc.code
print(json.dumps({"rc": rc, "torch": "torch" in sys.modules, "scipy": "scipy" in sys.modules,
                  "pipeline": "diffgi.pipeline" in sys.modules}))
"""


def _probe(*argv: str) -> tuple[dict, str]:
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=120)
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli_fast")
    save_pattern(root / "skirt.json", templates.make("skirt"))
    (root / "notes.json").write_text(json.dumps({"pipeline": "LabelPipeline", "task": "label", "labels": ["tee"]}))
    return root


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["drape", "{tmp}/missing.json", "{tmp}/o.obj"], "no such pattern file"),
        (["drape", "{tmp}/skirt.json", "{tmp}/o.ply"], "give an .obj"),
        (["drape", "{tmp}/skirt.json", "{tmp}/o.obj", "--relax", "-1"], "relax must be >= 0"),
        (["drape", "{tmp}/skirt.json", "{tmp}/o.obj", "--steps", "0"], "steps must be at least 1"),
        (["drape", "{tmp}/skirt.json", "{tmp}/o.obj", "--weights", "{tmp}"], "not a pipeline folder"),
        (["generate", "--label", "coat", "{tmp}/g.obj"], "unknown label 'coat'"),
        (["generate", "--image", "{tmp}/none.png", "{tmp}/g.obj"], "no such image"),
        (["info", "{tmp}/missing.json"], "no such pattern file"),
    ],
)
def test_bad_input_is_answered_before_torch_is_imported(files, argv, message):
    got, err = _probe(*[a.format(tmp=files) for a in argv])
    assert got["rc"] == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert not got["torch"] and not got["pipeline"]
    assert not (files / "o.obj").exists() and not (files / "g.obj").exists()


def test_a_folder_of_another_pipeline_is_refused_before_torch(files):
    weights = files / "label_only"
    weights.mkdir(exist_ok=True)
    (weights / "pipeline.json").write_text((files / "notes.json").read_text())
    got, err = _probe("drape", str(files / "skirt.json"), str(files / "o.obj"), "--weights", str(weights))
    assert got["rc"] == 2 and "but a DrapePipeline was asked for" in err and not got["torch"]


@pytest.mark.parametrize("argv", [["--help"], ["drape", "--help"], ["info", str(TEE)]])
def test_help_and_info_import_neither_torch_nor_scipy(argv):
    got, _ = _probe(*argv)
    assert got["rc"] == 0 and not got["torch"] and not got["scipy"]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_stage_shows_its_line_and_time_on_a_terminal_only():
    tty = _Terminal()
    with cli._Stage("loading the drape model", tty):
        pass
    assert tty.getvalue().startswith("diffgi: loading the drape model ...") and tty.getvalue().endswith(" s\n")
    failed = _Terminal()
    with pytest.raises(ValueError), cli._Stage("draping", failed):
        raise ValueError("boom")
    assert failed.getvalue() == "diffgi: draping ... failed\n"
    piped = io.StringIO()
    with cli._Stage("draping", piped):
        pass
    assert piped.getvalue() == ""  # a captured stderr keeps only the one-line errors
