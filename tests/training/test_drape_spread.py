"""The physics drape's own spread: a garment of a dataset draped again, exactly and from a jittered start."""

from __future__ import annotations

import json

import pytest

from training import drape_spread, make_dataset

pytest.importorskip("newton")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("spread") / "ds"
    assert make_dataset.main(["--n", "1", "--out", str(out), "--coarse", "--resolution", "64"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["garments"][0]["split"] = "test"  # one garment, wherever its seed put it
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


def test_the_same_start_redrapes_exactly_and_a_jitter_moves_the_garment(data):
    exact, rows = drape_spread.physics_spread(data, "test", jitter_mm=0.0, progress=False)
    assert len(rows) == 1 and exact["garments"] == 1
    assert exact["vertex error (cm)"] < 1e-3  # the engine is deterministic; only the OBJ's rounding is left
    moved, _ = drape_spread.physics_spread(data, "test", jitter_mm=1.0, progress=False)
    assert moved["vertex error (cm)"] > 10 * exact["vertex error (cm)"] + 1e-3
    assert moved["p95 vertex error (cm)"] >= moved["vertex error (cm)"]
    # the vertex mean of two jittered drapes: the first of them (seed 1) and another (seed 2)
    pair, _ = drape_spread.physics_spread(data, "test", jitter_mm=1.0, progress=False, mean_of=2)
    assert exact["vertex error (cm)"] < pair["vertex error (cm)"] != moved["vertex error (cm)"]
    with pytest.raises(ValueError, match="mean_of"):
        drape_spread.physics_spread(data, "test", mean_of=0, progress=False)


def test_cli_prints_the_table_and_refuses_bad_input(data, tmp_path, capsys):
    out = tmp_path / "spread.md"
    assert drape_spread.main(["--data", str(data), "--split", "test", "--jitter-mm", "0", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "start jittered 0 mm" in printed and out.read_text().strip() == printed.strip()
    assert drape_spread.main(["--data", str(tmp_path / "nothing"), "--split", "test"]) == 2
    assert drape_spread.main(["--data", str(data), "--jitter-mm", "-1", "--split", "test"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("drape_spread: error: ") for line in err)
    assert "manifest" in err[0] and "-1" in err[1]
