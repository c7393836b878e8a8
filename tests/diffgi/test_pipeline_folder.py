"""A broken pipeline folder is refused with the project's own error, naming the file and the entry; a config that
would allocate far more than its weights hold is refused before anything is allocated."""

from __future__ import annotations

import json
import random
import shutil

import pytest
from helpers import tiny_drape_pipeline
from hypothesis import given, settings
from hypothesis import strategies as st

from diffgi.pipeline import DrapePipeline


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipe") / "drape"
    tiny_drape_pipeline().save_pretrained(root)
    return root


def _edited(folder, tmp_path, name: str, edit) -> object:
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    path = copy / name
    d = json.loads(path.read_text())
    edit(d)
    path.write_text(json.dumps(d))
    return copy


@pytest.mark.parametrize(("name", "edit", "message"), [
    ("pipeline.json", lambda d: d.update(steps="4"), "steps must be a whole number"),
    ("pipeline.json", lambda d: d.update(colour="red"), r"unknown entries \['colour'\]"),
    ("pipeline.json", lambda d: d.update(vae="/etc"), "vae must be a folder inside the pipeline folder or beside"),
    ("pipeline.json", lambda d: d.update(vae="../../elsewhere"), "vae must be a folder"),
    ("pipeline.json", lambda d: d.update(latent_scale=[1, 2]), "latent_scale must be a list of 4 numbers"),
    ("pipeline.json", lambda d: d.update(guidance=float("nan")), "guidance must be a number"),
    ("pipeline.json", lambda d: d.update(ensemble=10**30), "ensemble must be a whole number"),
    ("pipeline.json", lambda d: d.update(method="rk45"), "unknown sampler method"),
    ("generator/config.json", lambda d: d.update(channels=[65536] * 4), "the weights do not fit this UNetTiny"),
    ("generator/config.json", lambda d: d.update(groups=0), "the config does not describe a UNetTiny"),
    ("generator/config.json", lambda d: d.update(wings=2), "the config does not describe a UNetTiny"),
    ("vae/config.json", lambda d: d.update(model="Other"), "holds a 'Other', not a DiffGIVAE"),
])
def test_a_broken_folder_names_the_file_and_the_entry(folder, tmp_path, name, edit, message):
    copy = _edited(folder, tmp_path, name, edit)
    with pytest.raises(ValueError, match=message) as info:
        DrapePipeline.from_pretrained(copy)
    assert str(copy) in str(info.value)


def test_deep_nesting_and_garbage_are_refused(folder, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    (copy / "pipeline.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match="pipeline.json"):
        DrapePipeline.from_pretrained(copy)
    (copy / "pipeline.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match="pipeline.json"):
        DrapePipeline.from_pretrained(copy)


VALUES = st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=True),
                   st.text(max_size=8), st.lists(st.integers(-3, 70000), max_size=5), st.just({}))


@settings(max_examples=60, deadline=None)
@given(which=st.sampled_from(["pipeline.json", "generator/config.json", "vae/config.json"]), pick=st.integers(0, 10**6),
       value=VALUES, delete=st.booleans())
def test_a_mutated_folder_loads_or_fails_cleanly(folder, tmp_path_factory, which, pick, value, delete):
    copy = tmp_path_factory.mktemp("m") / "drape"
    shutil.copytree(folder, copy)
    path = copy / which
    d = json.loads(path.read_text())
    key = random.Random(pick).choice(sorted(d))
    if delete:
        del d[key]
    else:
        d[key] = value
    path.write_text(json.dumps(d))
    try:
        DrapePipeline.from_pretrained(copy)
    except (ValueError, FileNotFoundError):
        pass


@pytest.mark.parametrize(("entry", "value", "message"), [
    ("layers_per_block", 2**64, "layers_per_block = 18446744073709551616 is out of range"),
    ("layers_per_block", 100_000, "is out of range \\(at most 256\\)"),
    ("cond_size", 2**64, "cond_size = 18446744073709551616 is out of range"),
    ("channels", [8] * 1000, "channels lists 1000 entries"),
])
def test_a_config_that_would_take_ages_to_build_is_refused_first(folder, tmp_path, entry, value, message):
    copy = _edited(folder, tmp_path, "generator/config.json", lambda d: d.update({entry: value}))
    with pytest.raises(ValueError, match=message):
        DrapePipeline.from_pretrained(copy)
