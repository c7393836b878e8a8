"""The physics drape's own spread: a garment of a dataset draped again, exactly and from a jittered start."""

from __future__ import annotations

import json

import pytest
from gen_fixtures import tiny_drape_pipeline

from training import drape_spread, make_dataset

pytest.importorskip("newton")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("spread") / "ds"
    assert make_dataset.main(["--n", "1", "--out", str(out), "--coarse", "--resolution", "64",
                              "--sampler", "templates"]) == 0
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


@pytest.fixture(scope="module")
def pipe_folder(tmp_path_factory):
    return tiny_drape_pipeline(tmp_path_factory, 64)


def test_through_a_pipeline_scores_the_drape_encoded_and_decoded(data, pipe_folder, capsys):
    """``--through``: the re-drape goes through the pipeline's VAE; unjittered, that is the stored drape's
    own encoding (``evaluate --task drape --encoded``)."""
    from diffgi.garment.io.native import load_pattern
    from diffgi.obj_io import read_obj
    from diffgi.pipeline import DrapePipeline
    from training import drape_eval

    exact, rows = drape_spread.physics_spread(data, "test", jitter_mm=0.0, progress=False, through=pipe_folder,
                                              samples=2000)
    folder = data / "garments" / rows[0][0]
    pattern = load_pattern(folder / "pattern.json")
    stored = drape_eval.encoded_drape(DrapePipeline.from_pretrained(pipe_folder), folder, pattern, seed=1)
    reference = read_obj(folder / "drape.obj")
    want = drape_eval.score_drape(stored, reference, pattern, 2000, seed=1)
    for key in ("vertex error (cm)", "panel shift (cm)", "CD (1e-3)", "BCD"):  # the same image, the same latent
        assert exact[key] == pytest.approx(want[key], rel=1e-6), key
    assert exact["vertex error (cm)"] > 0.1  # a random VAE: far from the drape it was given
    assert {"CD (1e-3)", "BCD", "seam gap after (mm)"} <= set(exact) and "latency (ms)" not in exact
    plain, _ = drape_spread.physics_spread(data, "test", jitter_mm=0.0, progress=False)
    assert plain["vertex error (cm)"] < 1e-3 < exact["vertex error (cm)"]
    assert drape_spread.main(["--data", str(data), "--split", "test", "--mean-of", "2", "--through",
                              str(pipe_folder), "--samples", "2000"]) == 0
    printed = capsys.readouterr().out
    assert "mean of 2 drapes, encoded and decoded" in printed and "| CD (1e-3) |" in printed
    assert drape_spread.main(["--data", str(data), "--split", "test", "--through", str(data / "nothing")]) == 2
