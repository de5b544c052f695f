"""Bad input gets a clear error naming the scene and the file, and loses nothing."""

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import read_logs, run_workflow
from run_sfm import SfmOptions, check_image_folder, held_out_names, readable_images
import run_sfm
from stage_io import StageError, atomic_output, setup_logging


def write_noise_images(folder: Path, count: int, size=(160, 120), seed=0):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for i in range(count):
        Image.fromarray(rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)).save(folder / f"img_{i}.jpg")


def test_missing_image_folder(tmp_path):
    with pytest.raises(StageError, match=r"scene s1: image folder .*nowhere does not exist"):
        check_image_folder("s1", tmp_path / "nowhere")


def test_empty_image_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no photos here")
    with pytest.raises(StageError, match=r"scene s1: image folder .*empty contains no images"):
        check_image_folder("s1", tmp_path / "empty")


def test_corrupt_image_is_skipped_with_warning(tmp_path, caplog):
    write_noise_images(tmp_path, 2)
    (tmp_path / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 this is not a jpeg")
    data = (tmp_path / "img_1.jpg").read_bytes()
    (tmp_path / "truncated.jpg").write_bytes(data[: len(data) // 3])
    logger = setup_logging()
    logger.propagate = True
    with caplog.at_level("WARNING", logger="hybridmap"):
        good = readable_images("s1", tmp_path, sorted(p.name for p in tmp_path.iterdir()))
    assert good == ["img_0.jpg", "img_1.jpg"]
    assert "skipping unreadable image" in caplog.text and "broken.jpg" in caplog.text and "truncated.jpg" in caplog.text


def test_query_list_naming_missing_images(tmp_path):
    listing = tmp_path / "queries.txt"
    listing.write_text("img_0.jpg\nghost.jpg\n")
    with pytest.raises(
        StageError, match=r"scene s1: query list .*queries.txt names 1 image\(s\) not in the image folder: ghost.jpg"
    ):
        held_out_names("s1", listing, ["img_0.jpg", "img_1.jpg"])


def test_sfm_without_model_names_scene_and_cause(tmp_path):
    write_noise_images(tmp_path / "images", 3)
    options = SfmOptions.from_config({"max_image_size": 160})
    setup_logging()
    with pytest.raises(StageError, match=r"scene noise: SfM produced no model from 3 images; likely cause"):
        run_sfm.main(
            "noise", tmp_path / "images", tmp_path / "out" / "model", tmp_path / "out" / "database.db", options
        )
    assert not (tmp_path / "out" / "model").exists() and not (tmp_path / "out" / "database.db").exists()
    assert not list((tmp_path / "out").iterdir()), "temporary outputs left behind"


def test_atomic_output_keeps_previous_file_on_failure(tmp_path):
    target = tmp_path / "result.txt"
    target.write_text("previous")
    with pytest.raises(RuntimeError):
        with atomic_output(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "previous"
    assert list(tmp_path.iterdir()) == [target]


@pytest.mark.parametrize(
    "config, message",
    [
        (
            {"scenes": {"a": {"images": "x"}}, "sfm": {"max_imge_size": 3}},
            "config error at sfm: .*'max_imge_size' is not a known key",
        ),
        (
            {"scenes": {"a": {"images": "x"}}, "sfm": {"max_image_size": "big"}},
            "config error at sfm.max_image_size: 'big' is not of type 'integer'",
        ),
        ({"scenes": {"a": {"imgs": "x"}}}, "config error at scenes.a: a scene needs exactly one source"),
        ({"scenes": {}}, "config error at scenes"),
    ],
)
def test_schema_violation_fails_before_any_job(tmp_path, config, message):
    result = run_workflow(tmp_path, config, "-n", check=False)
    assert result.returncode != 0
    import re

    assert re.search(message, result.stdout + result.stderr), result.stdout + result.stderr


def test_each_bad_scene_reports_its_own_error(tmp_path):
    """With --keep-going every bad scene runs and reports its own error."""
    write_noise_images(tmp_path / "good", 1)
    config = {
        "scenes": {
            "missing": {"images": "does/not/exist"},
            "listbad": {"images": "good", "queries": "list.txt"},
        },
    }
    (tmp_path / "list.txt").write_text("ghost.jpg\n")
    result = run_workflow(
        tmp_path, config, "--keep-going", "results/missing/sfm/model", "results/listbad/queries.h5", check=False
    )
    assert result.returncode != 0
    logs = read_logs(tmp_path)
    assert "scene missing: image folder does/not/exist does not exist" in logs
    assert "scene listbad: query list list.txt names 1 image(s) not in the image folder: ghost.jpg" in logs


def test_intrinsics_with_wrong_image_size(tmp_path):
    from text_formats import Camera

    write_noise_images(tmp_path / "images", 2)
    database = tmp_path / "database.db"
    options = SfmOptions.from_config({"max_image_size": 160})
    run_sfm.extract_features(
        database, tmp_path / "images", ["img_0.jpg", "img_1.jpg"], options, 1, per_image_cameras=True
    )
    wrong = {"img_0.jpg": Camera("PINHOLE", 640, 480, (500.0, 500.0, 320.0, 240.0))}
    with pytest.raises(
        StageError, match=r"scene s1: .*intrinsics.txt gives img_0.jpg a size of 640x480, but the image is 160x120"
    ):
        run_sfm.apply_known_intrinsics("s1", database, wrong, tmp_path / "intrinsics.txt")
