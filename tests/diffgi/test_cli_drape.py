"""``diffgi drape`` and ``diffgi generate`` on tiny random pipelines; pattern formats told apart by content."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from helpers import REPO

from diffgi import cli
from diffgi.garment import templates
from diffgi.garment.io import load_any, sniff
from diffgi.garment.io.dxf import save_dxf
from diffgi.garment.io.native import pattern_to_dict, save_pattern
from diffgi.image_io import write_image
from diffgi.models.dit import LabelDiT
from diffgi.models.unet import unet_from_preset
from diffgi.models.vae import DiffGIVAE
from diffgi.obj_io import read_obj
from diffgi.pipeline import DrapePipeline, LabelPipeline, PipelineConfig


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    root = tmp_path_factory.mktemp("weights")
    torch.manual_seed(0)
    DrapePipeline(DiffGIVAE("tiny"), unet_from_preset("UNet-Test"), PipelineConfig("occupancy", steps=1)) \
        .save_pretrained(root / "drape")
    LabelPipeline(DiffGIVAE("tiny"), LabelDiT(2, hidden_size=32, depth=1, num_heads=2),
                  PipelineConfig("label", steps=1, labels=("skirt", "tee"))).save_pretrained(root / "label")
    return root


def test_formats_are_told_apart_by_content(tmp_path, garmentcode_dir):
    pattern = templates.make("skirt")
    save_pattern(tmp_path / "a.txt", pattern)  # the suffix does not matter
    save_dxf(tmp_path / "b.dat", pattern)
    spec = sorted(garmentcode_dir.glob("*specification.json"))[0]
    assert [sniff(tmp_path / "a.txt"), sniff(tmp_path / "b.dat"), sniff(spec)] == ["native", "dxf", "garmentcode"]
    assert load_any(tmp_path / "a.txt").panel_names == pattern.panel_names
    assert len(load_any(tmp_path / "b.dat").panels) == len(pattern.panels)
    neurips = REPO / "tests" / "data" / "patterns" / "neurips21_tee_specification.json"
    project = tmp_path / "e.dgs"
    project.write_text(json.dumps({"format": "diffgi-studio-project", "version": 1,
                                   "pattern": pattern_to_dict(pattern)}))
    assert [sniff(neurips), sniff(project)] == ["neurips21", "project"]
    assert load_any(project) == pattern and len(load_any(neurips).panels) == 6
    (tmp_path / "c.json").write_text('{"hello": 1}')
    with pytest.raises(ValueError, match="neither a native pattern, a project nor a GarmentCode"):
        sniff(tmp_path / "c.json")
    (tmp_path / "d.bin").write_bytes(b"\x00\x01garbage")
    with pytest.raises(ValueError, match="not a pattern file"):
        sniff(tmp_path / "d.bin")


def test_drape_command_writes_an_obj_with_panels_and_uvs(weights, tmp_path, capsys):
    pattern = templates.make("skirt")
    save_pattern(tmp_path / "skirt.json", pattern)
    out = tmp_path / "out" / "skirt.obj"
    args = ["drape", str(tmp_path / "skirt.json"), str(out), "--weights", str(weights / "drape"), "--no-weld",
            "--gi", str(tmp_path / "skirt.exr")]
    assert cli.main(args) == 0
    text = capsys.readouterr().out
    assert "vertices" in text and "edge stretch p50/p95/p99" in text  # and its plausibility report
    mesh = read_obj(out)
    assert mesh.group_names == pattern.panel_names and mesh.uvs_t2 is not None
    assert (tmp_path / "skirt.exr").is_file()
    first = mesh.verts_v3.copy()
    assert cli.main(args) == 0
    assert np.array_equal(read_obj(out).verts_v3, first)  # the same seed, the same garment
    assert cli.main(args + ["--relax", "4"]) == 0
    relaxed = read_obj(out)
    assert np.array_equal(relaxed.faces_f3, mesh.faces_f3) and not np.allclose(relaxed.verts_v3, first)


def test_a_pipeline_that_drapes_by_its_student_and_samples_when_asked(weights, tmp_path, capsys):
    import dataclasses
    import shutil

    folder = tmp_path / "drape"
    shutil.copytree(weights / "drape", folder)
    pipe = DrapePipeline.from_pretrained(folder, runtime="torch")
    torch.manual_seed(7)
    pipe.student = unet_from_preset("UNet-Test")
    pipe.config = dataclasses.replace(pipe.config, student="student", use_student=True)
    pipe.save_pretrained(folder)
    loaded = DrapePipeline.from_pretrained(folder, runtime="torch")
    assert loaded.config.use_student and loaded.config.student == "student"
    pattern = templates.make("skirt")
    by_default, sampled = loaded(pattern, relax=0), loaded(pattern, relax=0, student=False)
    assert torch.equal(by_default.latent, loaded(pattern, relax=0, student=True).latent)
    assert not torch.equal(by_default.latent, sampled.latent)
    assert torch.equal(sampled.latent, DrapePipeline.from_pretrained(weights / "drape", runtime="torch")(
        pattern, relax=0).latent)  # sampling is the generator's, as without a student
    save_pattern(tmp_path / "skirt.json", pattern)
    out = tmp_path / "skirt.obj"
    base = ["drape", str(tmp_path / "skirt.json"), str(out), "--weights", str(folder), "--relax", "0"]
    assert cli.main(base) == 0
    assert "skirt.json by the student" in out.read_text()
    np.testing.assert_allclose(read_obj(out).verts_v3, by_default.mesh.verts_v3, atol=1e-5)
    assert cli.main(base + ["--sample"]) == 0 and "skirt.json seed 0" in out.read_text()
    np.testing.assert_allclose(read_obj(out).verts_v3, sampled.mesh.verts_v3, atol=1e-5)
    capsys.readouterr()
    config = json.loads((folder / "pipeline.json").read_text())
    (folder / "pipeline.json").write_text(json.dumps({**config, "student": ""}))
    assert cli.main(base) == 2
    assert "use_student needs a student folder" in capsys.readouterr().err


def test_the_command_leaves_after_torch_with_its_output_written_and_its_exit_code(weights, tmp_path):
    """``diffgi`` (``cli.run``) skips the interpreter's teardown once torch is loaded: the OBJ and the printed
    report are complete and the exit code is main's."""
    import os
    import subprocess
    import sys

    save_pattern(tmp_path / "skirt.json", templates.make("skirt"))
    out = tmp_path / "skirt.obj"
    env = {**os.environ, "DIFFGI_RUNTIME": "torch"}
    ran = subprocess.run([sys.executable, "-m", "diffgi.cli", "drape", str(tmp_path / "skirt.json"), str(out),
                          "--weights", str(weights / "drape"), "--no-weld"], capture_output=True, text=True,
                         timeout=300, env=env, cwd=REPO)
    assert ran.returncode == 0, ran.stderr[-2000:]
    assert "vertices" in ran.stdout and "edge stretch p50/p95/p99" in ran.stdout
    assert len(read_obj(out).faces_f3) > 100
    bad = subprocess.run([sys.executable, "-m", "diffgi.cli", "drape", str(tmp_path / "skirt.json"), str(out),
                          "--weights", str(tmp_path)], capture_output=True, text=True, timeout=300, env=env, cwd=REPO)
    assert bad.returncode == 2 and bad.stderr.strip().startswith("diffgi: error:")
    usage = subprocess.run([sys.executable, "-m", "diffgi.cli", "drape"], capture_output=True, text=True,
                           timeout=300, env=env, cwd=REPO)
    assert usage.returncode == 2 and "the following arguments are required" in usage.stderr


def test_drape_and_generate_errors(weights, tmp_path, capsys):
    save_pattern(tmp_path / "p.json", templates.make("skirt"))
    assert cli.main(["drape", str(tmp_path / "p.json"), str(tmp_path / "o.obj"), "--weights",
                     str(tmp_path / "none")]) == 2
    assert "not a pipeline folder" in capsys.readouterr().err
    assert cli.main(["drape", str(tmp_path / "missing.json"), str(tmp_path / "o.obj")]) == 2
    assert "no such pattern file" in capsys.readouterr().err
    assert cli.main(["drape", str(tmp_path / "p.json"), str(tmp_path / "o.ply")]) == 2
    assert "give an .obj" in capsys.readouterr().err
    assert cli.main(["drape", str(tmp_path / "p.json"), str(tmp_path / "o.obj"), "--weights", str(weights / "drape"),
                     "--relax", "-2"]) == 2
    assert "relax must be >= 0" in capsys.readouterr().err
    assert cli.main(["generate", "--label", "coat", str(tmp_path / "g.obj"), "--weights", str(weights / "label")]) == 2
    assert "unknown label 'coat'" in capsys.readouterr().err
    import OpenImageIO as oiio

    write_image(tmp_path / "grey.png", np.zeros((8, 8, 1), np.uint8), oiio.ImageSpec(8, 8, 1, oiio.UINT8))
    assert cli.main(["generate", "--image", str(tmp_path / "grey.png"), str(tmp_path / "g.obj"), "--weights",
                     str(weights / "label")]) == 2
    assert "1-channel image" in capsys.readouterr().err
    assert not (tmp_path / "o.obj").exists() and not (tmp_path / "g.obj").exists()


def test_generate_label(weights, tmp_path, capsys):
    import shutil

    from diffgi.garment_regions import GarmentRegions

    assert cli.main(["generate", "--label", "tee", str(tmp_path / "g.obj"), "--weights", str(weights / "label"),
                     "--guidance", "1.0"]) == 0
    assert len(read_obj(tmp_path / "g.obj").faces_f3) > 0
    folder = tmp_path / "label"  # the same weights, with regions that put a tee's cloth far from any sample
    shutil.copytree(weights / "label", folder)
    GarmentRegions.build([("tee", np.full((10, 3), 50.0))]).save(folder)
    capsys.readouterr()
    assert cli.main(["generate", "--label", "tee", str(tmp_path / "h.obj"), "--weights", str(folder),
                     "--guidance", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "note: not yet a whole garment:" in out and "not shaped like a tee (100% of the cloth where" in out
    assert out.strip().endswith("try another --seed or more --tries")


def test_generate_by_pattern_drapes_a_design_and_writes_its_pattern(weights, tmp_path, capsys):
    from diffgi.garment.io.native import load_pattern
    from diffgi.label_by_pattern import design_for

    out = tmp_path / "skirt.obj"
    assert cli.main(["generate", "--label", "skirt", "--by-pattern", str(out), "--weights", str(weights / "drape"),
                     "--seed", "3", "--tries", "1"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("label skirt by pattern (design 3): ") and f"pattern -> {tmp_path / 'skirt.pattern.json'}" \
        in text and "drape" in text.lower()
    pattern = load_pattern(tmp_path / "skirt.pattern.json")
    assert pattern == design_for("skirt", 3)
    assert set(read_obj(out).group_names) == {p.name for p in pattern.panels}
    for argv, message in ((["--image", str(out)], "give --label FAMILY, not --image"),
                          (["--label", "coat"], "no designs of family 'coat'"),
                          (["--label", "skirt", "--guidance", "2"], "--guidance is for the label and image")):
        assert cli.main(["generate", *argv, "--by-pattern", str(tmp_path / "x.obj"), "--weights",
                         str(weights / "drape")]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "x.obj").exists()


def test_generate_image(tmp_path):
    pytest.importorskip("transformers")
    import OpenImageIO as oiio

    from diffgi.models.conditioning import DinoEncoder
    from diffgi.models.dit import ImageDiT
    from diffgi.pipeline import ImagePipeline

    torch.manual_seed(0)
    dino = DinoEncoder.from_config({"hidden_size": 32, "num_hidden_layers": 1, "num_attention_heads": 2,
                                    "intermediate_size": 64, "patch_size": 8, "image_size": 32})
    ImagePipeline(DiffGIVAE("tiny"), ImageDiT(cond_dim=32, hidden_size=32, depth=1, num_heads=2),
                  PipelineConfig("image", steps=1), dino).save_pretrained(tmp_path / "image")
    rgba = np.random.default_rng(0).integers(0, 256, (24, 24, 4), dtype=np.uint8)
    write_image(tmp_path / "front.png", rgba, oiio.ImageSpec(24, 24, 4, oiio.UINT8))  # alpha is dropped
    assert cli.main(["generate", "--image", str(tmp_path / "front.png"), str(tmp_path / "g.obj"), "--weights",
                     str(tmp_path / "image")]) == 0
    assert len(read_obj(tmp_path / "g.obj").faces_f3) > 0
