"""Adding photos to a mapped scene extends the previous model instead of redoing it."""

import re
import shutil

import h5py
import pycolmap
import yaml

from conftest import run_workflow
from run_sfm import list_images


def test_adding_photos_processes_only_new_images(tiny_workflow, tmp_path):
    data = tiny_workflow / "results" / "tiny" / "data"
    all_names = list_images(data / "images")
    first, added = all_names[:-2], all_names[-2:]
    photos = tmp_path / "photos"
    photos.mkdir()
    for name in first:
        shutil.copy(data / "images" / name, photos / name)
    config = {
        "scenes": {
            "grow": {
                "images": "photos",
                "intrinsics": str(data / "gt" / "intrinsics.txt"),
                "reference_poses": str(data / "gt" / "poses.txt"),
            }
        },
        "sfm": {"max_image_size": 640},
    }
    target = "results/grow/sfm/model"
    run_workflow(tmp_path, config, target)
    log = tmp_path / "logs" / "sfm" / "grow.log"
    assert "full reconstruction: no previous run" in log.read_text()

    for name in added:
        shutil.copy(data / "images" / name, photos / name)
    run_workflow(tmp_path, config, target)
    text = log.read_text()
    assert f"continuing the previous model: 2 new image(s): {added[0]}, {added[1]}" in text
    # COLMAP extracted exactly the two new photos ...
    assert re.findall(r"Processed file \[\d+/(\d+)\]", text) == ["2", "2"]
    # ... and matched only the pairs that involve one of them.
    expected_pairs = len(first) * len(added) + len(added) * (len(added) - 1) // 2
    assert f"matched {expected_pairs} new image pairs" in text
    # Registered into the old model without a global bundle adjustment.
    assert "registered 2 new image(s) into the previous model (local bundle adjustment only)" in text
    rec = pycolmap.Reconstruction(tmp_path / target)
    assert rec.num_reg_images() == len(all_names)

    # A full rebuild can still be asked for.
    config["sfm"]["full_rebuild"] = True
    run_workflow(tmp_path, config, target)
    assert "full reconstruction: full rebuild requested" in log.read_text()


def test_unchanged_photos_keep_the_vocabulary(tiny_workflow, tmp_path):
    """Training again on scenes that did not grow keeps the vocabulary byte for
    byte (vocabulary.retrain_growth), so maps keep their word ids; with
    retrain_growth 0 it is trained again."""
    workdir = tmp_path / "work"
    shutil.copytree(tiny_workflow, workdir, symlinks=True)
    vocabulary = workdir / "results" / "_shared" / "vocabulary.h5"
    previous = workdir / "results" / "_shared" / "vocabulary.previous.h5"
    assert previous.read_bytes() == vocabulary.read_bytes()
    before = vocabulary.read_bytes()
    log = workdir / "logs" / "train_vocabulary" / "_shared.log"
    config = yaml.safe_load((workdir / "test-config.yaml").read_text())
    run_workflow(workdir, config, "results/tiny/map.h5", "--forcerun", "train_shared_vocabulary")
    text = log.read_text()
    assert "kept the vocabulary 'results/_shared/vocabulary.previous.h5'" in text
    assert "grew by 0.0%" in text and "training" not in text
    assert vocabulary.read_bytes() == before
    with h5py.File(workdir / "results" / "tiny" / "map.h5", "r") as f:
        map_vocabulary = f.attrs["vocabulary_id"]
    with h5py.File(vocabulary, "r") as f:
        assert f.attrs["vocabulary_id"] == map_vocabulary

    config.setdefault("vocabulary", {})["retrain_growth"] = 0
    run_workflow(workdir, config, "results/tiny/map.h5", "--forcerun", "train_shared_vocabulary")
    text = log.read_text()
    assert "training a new vocabulary instead of keeping" in text and "retrain_growth is 0" in text
