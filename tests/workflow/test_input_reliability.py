"""Issue #14: bad input that used to give a silent wrong result or a traceback
now gives a correct result or a one-line error naming the scene, the file and
the cause (before SfM runs, where it can be known then)."""

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import run_sfm
from run_sfm import SfmOptions
from stage_io import StageError, setup_logging
from text_formats import Camera, FormatError, camera_problem, read_intrinsics, read_poses


def write_noise_images(folder: Path, count: int, size=(160, 120), seed=0, suffix=".jpg"):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for i in range(count):
        Image.fromarray(rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)).save(folder / f"img_{i}{suffix}")


def intrinsics_file(path: Path, names, params="PINHOLE 160 120 150 150 80 60") -> Path:
    path.write_text("".join(f"{name} {params}\n" for name in names))
    return path


def pose_file(path: Path, names) -> Path:
    path.write_text("".join(f"{name} 1 0 0 0 {i} 0 0\n" for i, name in enumerate(names)))
    return path


def run_main(tmp_path, **kwargs):
    setup_logging()
    options = SfmOptions.from_config({"max_image_size": 160})
    out = tmp_path / "out"
    run_sfm.main("s1", tmp_path / "images", out / "model", out / "database.db", options, **kwargs)


NAMES = [f"img_{i}.jpg" for i in range(3)]


# ---- case 2: implausible intrinsics are refused up front -------------------


@pytest.mark.parametrize(
    "camera, message",
    [
        (Camera("PINHOLE", 160, 120, (0.0, 150.0, 80.0, 60.0)), "focal length 0 px is outside"),
        (Camera("SIMPLE_PINHOLE", 160, 120, (float("nan"), 80.0, 60.0)), "non-finite parameter"),
        (Camera("SIMPLE_PINHOLE", 160, 120, (-150.0, 80.0, 60.0)), "focal length -150 px"),
        (
            Camera("PINHOLE", 160, 120, (150.0, 150.0, 400.0, 60.0)),
            r"principal point \(400, 60\) is outside the 160x120 image",
        ),
        (Camera("SIMPLE_RADIAL", 160, 120, (150.0, 80.0, 60.0, 4.0)), r"distortion parameter 4 is beyond \+-1"),
        (Camera("SIMPLE_RADIAL", 160, 120, (60.0, 80.0, 60.0, -0.9)), "distortion folds back"),
        (Camera("OPENCV", 160, 120, (60.0, 60.0, 80.0, 60.0, -0.8, 0.0, 0.0, 0.0)), "distortion folds back"),
    ],
)
def test_implausible_camera_is_named(tmp_path, camera, message):
    import re

    assert re.search(message, camera_problem(camera) or "")
    path = tmp_path / "intrinsics.txt"
    path.write_text(f"a.jpg {camera.model} {camera.width} {camera.height} {' '.join(map(str, camera.params))}\n")
    with pytest.raises(FormatError, match=rf"intrinsics.txt:1: camera of a.jpg: {message}"):
        read_intrinsics(path)


@pytest.mark.parametrize(
    "camera",
    [
        Camera("PINHOLE", 1600, 1200, (2892.3, 2883.2, 823.7, 619.6)),  # DTU
        Camera("SIMPLE_RADIAL", 400, 300, (360.0, 200.0, 150.0, -0.3)),
        Camera("OPENCV", 640, 480, (500.0, 500.0, 320.0, 240.0, -0.2, 0.05, 0.001, -0.001)),
        Camera("OPENCV_FISHEYE", 640, 480, (250.0, 250.0, 320.0, 240.0, 0.1, 0.01, 0.0, 0.0)),
    ],
)
def test_plausible_cameras_pass(camera):
    assert camera_problem(camera) is None


def test_zero_focal_intrinsics_fail_before_sfm(tmp_path):
    write_noise_images(tmp_path / "images", 3)
    intrinsics = intrinsics_file(tmp_path / "intrinsics.txt", NAMES, "PINHOLE 160 120 0 0 80 60")
    with pytest.raises(StageError, match=r"scene s1: .*intrinsics.txt:1: camera of img_0.jpg: focal length 0 px"):
        run_main(tmp_path, intrinsics=intrinsics)
    assert not (tmp_path / "out" / "database.db").exists()


# ---- case 3: an empty or unmatched reference_poses file is an error -------


def test_empty_reference_poses(tmp_path):
    write_noise_images(tmp_path / "images", 3)
    (tmp_path / "poses.txt").write_text("# name qw qx qy qz tx ty tz\n")
    with pytest.raises(StageError, match=r"scene s1: reference_poses .*poses.txt holds no poses"):
        run_main(tmp_path, reference_poses=tmp_path / "poses.txt")


def test_unmatched_reference_poses(tmp_path):
    write_noise_images(tmp_path / "images", 3)
    poses = pose_file(tmp_path / "poses.txt", ["other_0.jpg", "other_1.jpg", "img_0.jpg"])
    with pytest.raises(
        StageError,
        match=r"scene s1: reference_poses .*poses.txt names only 1 of the 3 mapping "
        r"image\(s\); Sim3 alignment needs at least 3 \(unmatched names: other_0.jpg",
    ):
        run_main(tmp_path, reference_poses=poses)


# ---- case 7: a mapping image missing from intrinsics ----------------------


def test_mapping_image_missing_from_intrinsics(tmp_path):
    write_noise_images(tmp_path / "images", 3)
    intrinsics = intrinsics_file(tmp_path / "intrinsics.txt", ["img_0.jpg", "img_1.jpg", "IMG_2.JPG"])
    with pytest.raises(
        StageError,
        match=r"scene s1: .*intrinsics.txt has no camera for 1 of 3 mapping image\(s\): "
        r"img_2.jpg; names differ only in case: img_2.jpg \(listed as IMG_2.JPG\)",
    ):
        run_main(tmp_path, intrinsics=intrinsics)


# ---- case 17: binary files as poses or intrinsics --------------------------


@pytest.mark.parametrize("reader", [read_poses, read_intrinsics])
@pytest.mark.parametrize(
    "data, message",
    [
        (b"\x89HDF\r\n\x1a\n\x00\x00\xff\xfe", r"not a UTF-8 text file \(byte 0x89 at offset 0\)"),
        (b"a.jpg 1 0 0 0\x00 1 2 3\n", r"not a text file \(NUL byte at offset 13\)"),
    ],
)
def test_binary_text_file_is_one_line_error(tmp_path, reader, data, message):
    path = tmp_path / "scene.h5"
    path.write_bytes(data)
    with pytest.raises(FormatError, match=rf"scene.h5: {message}"):
        reader(path)


def test_binary_reference_poses_in_sfm(tmp_path):
    write_noise_images(tmp_path / "images", 3)
    (tmp_path / "poses.bin").write_bytes(bytes(range(256)))
    with pytest.raises(StageError, match=r"scene s1: .*poses.bin: not a UTF-8 text file"):
        run_main(tmp_path, reference_poses=tmp_path / "poses.bin")


# ---- case 15: values that pass JSON Schema but fail after SfM -------------


SCHEMA = Path(__file__).resolve().parents[2] / "schemas" / "config.schema.yaml"


@pytest.mark.parametrize(
    "blocks, message",
    [
        ({"vocabulary": {"size": 100.0}}, "config error at vocabulary.size: 100.0 is not of type 'integer'"),
        ({"compression": {"K": 100.0}}, "config error at compression.K: 100.0 is not of type 'integer'"),
        ({"localization": {"seed": 2**64}}, "config error at localization.seed: 18446744073709551616 is out of range"),
        (
            {"localization": {"max_ransac_iterations": 10**12}},
            "config error at localization.max_ransac_iterations: 1000000000000 is out of range",
        ),
        (
            {"localization": {"max_ransac_iterations": 1e12}},
            "config error at localization.max_ransac_iterations: 1000000000000.0 is not of type 'integer'",
        ),
        ({"sfm": {"matcher": "vocab_tree"}}, "config error at sfm.vocab_tree_path: required by sfm.matcher vocab_tree"),
        (
            {"sfm": {"matcher": "vocab_tree", "vocab_tree_path": "nowhere.bin"}},
            "config error at sfm.vocab_tree_path: nowhere.bin is not a file",
        ),
    ],
)
def test_values_that_would_fail_after_sfm(blocks, message):
    from config_check import config_errors

    config = {"scenes": {"a": {"images": "x"}}, **blocks}
    assert any(e.startswith(message) for e in config_errors(config, SCHEMA)), config_errors(config, SCHEMA)


def test_integers_and_defaults_still_pass():
    from config_check import config_errors

    config = {
        "scenes": {"a": {"images": "x"}},
        "vocabulary": {"size": 100},
        "localization": {"seed": 2**31 - 1},
        "sweep": {"budgets": [0.01, 0.02]},
        "evaluation": {"thresholds": [[1, 2]]},
    }
    assert config_errors(config, SCHEMA) == []


def test_duplicate_config_key_fails_before_any_job(tmp_path):
    import subprocess
    import sys

    from conftest import SNAKEFILE

    (tmp_path / "images").mkdir()
    config = tmp_path / "dup.yaml"
    config.write_text(
        "scenes:\n  a: {images: images}\nsfm:\n  max_image_size: 400\nvocabulary: {size: 50}\nsfm:\n  seed: 1\n"
    )
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "snakemake",
            "-s",
            str(SNAKEFILE),
            "-d",
            str(tmp_path),
            "--configfile",
            str(config),
            "--cores",
            "1",
            "-n",
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode != 0
    assert f"config error in {config}:6: duplicate key sfm (first at line 3" in result.stdout + result.stderr


def test_duplicate_nested_key_is_found(tmp_path):
    from config_check import duplicate_key_errors

    path = tmp_path / "c.yaml"
    path.write_text("scenes:\n  a:\n    images: x\n    images: y\nsfm: {seed: 1}\n")
    assert duplicate_key_errors([path]) == [
        f"config error in {path}:4: duplicate key scenes.a.images (first at line 3; YAML would silently keep only the last)"
    ]
    path.write_text("scenes:\n  a: {images: x}\n")
    assert duplicate_key_errors([path]) == []


# ---- case 14: a missing ground_truth file fails that scene's evaluation only


def test_missing_ground_truth_does_not_stop_the_dag(tmp_path):
    """Building the DAG used to fail (MissingInputException) for every scene."""
    from conftest import run_workflow

    write_noise_images(tmp_path / "photos", 3)
    (tmp_path / "queries.txt").write_text("img_2.jpg\n")
    config = {
        "scenes": {
            "bad": {"images": "photos", "queries": "queries.txt", "ground_truth": "gt/missing.txt"},
            "good": {"images": "photos", "queries": "queries.txt"},
        }
    }
    result = run_workflow(tmp_path, config, "-n", "--keep-going", check=False)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "MissingInputException" not in output
    assert "results/bad/eval.json" in output and "results/good/poses.txt" in output


def test_evaluation_names_missing_ground_truth(tmp_path):
    import evaluate

    (tmp_path / "poses.txt").write_text("# no registered query\n")
    with pytest.raises(StageError, match=r"scene bad: gt/missing.txt: cannot read: No such file or directory"):
        evaluate.evaluate(
            "bad", tmp_path / "poses.txt", Path("gt/missing.txt"), tmp_path / "q.h5", tmp_path / "l.csv", None, [[1, 1]]
        )


# ---- case 13: temporaries of a killed sfm run are removed by the next run --


def test_sfm_removes_temporaries_of_a_killed_run(tmp_path):
    write_noise_images(tmp_path / "images", 3)
    out = tmp_path / "out"
    (out / "state").mkdir(parents=True)
    stale = [
        out / ".database.db.k3j2_x.tmp",
        out / ".database.db.k3j2_x.tmp-wal",
        out / ".database.db.k3j2_x.tmp-shm",
        out / ".model.a8f1.tmp",
        out / ".state.77zz.tmp",
    ]
    for path in stale:
        if path.name.startswith(".database"):
            path.write_bytes(b"half-written")
        else:
            (path / "mapping").mkdir(parents=True)
    keep = out / "notes.tmp"
    keep.write_text("not ours")
    with pytest.raises(StageError, match="SfM produced no model"):
        run_main(tmp_path)
    assert not [path for path in stale if path.exists()]
    assert keep.exists()


# ---- case 4: query photos that are mapping photos --------------------------


@pytest.mark.parametrize("layout", ["same folder", "subfolder", "copy"])
def test_queries_overlapping_mapping_images(tmp_path, layout):
    import shutil

    import extract_query_features

    write_noise_images(tmp_path / "images", 3)
    if layout == "same folder":
        queries = tmp_path / "images"
    elif layout == "subfolder":
        queries = tmp_path / "images" / "queries"
        write_noise_images(queries, 1, seed=5)
    else:
        queries = tmp_path / "queries"
        queries.mkdir()
        shutil.copy(tmp_path / "images" / "img_1.jpg", queries / "q.jpg")
        write_noise_images(queries, 1, seed=7)  # one genuine query beside the copy
    count = {"same folder": 3, "subfolder": 1, "copy": 1}[layout]
    message = rf"scene s1: {count} query photo\(s\) in .*{queries.name} are also mapping photos: "
    with pytest.raises(StageError, match=message + ".*; a map must not be scored on the photos it was built from"):
        run_main(tmp_path, queries=queries)
    with pytest.raises(StageError, match=message):
        extract_query_features.query_images("s1", queries, tmp_path / "images")


def test_distinct_query_folder_passes(tmp_path):
    import extract_query_features

    write_noise_images(tmp_path / "images", 3)
    write_noise_images(tmp_path / "queries", 2, seed=9)
    folder, names = extract_query_features.query_images("s1", tmp_path / "queries", tmp_path / "images")
    assert folder == tmp_path / "queries" and names == ["img_0.jpg", "img_1.jpg"]


# ---- case 6: EXIF orientation -----------------------------------------------


def rotate_tag(path: Path, orientation: int = 6) -> None:
    image = Image.open(path)
    exif = Image.Exif()
    exif[0x0112] = orientation
    image.save(path, exif=exif.tobytes())


def test_rotated_mapping_photo_is_refused(tmp_path):
    write_noise_images(tmp_path / "images", 3)
    rotate_tag(tmp_path / "images" / "img_1.jpg")
    with pytest.raises(
        StageError,
        match=r"scene s1: 1 photo\(s\) have an EXIF orientation that rotates or mirrors "
        r"them: .*images/img_1.jpg \(orientation 6\); COLMAP ignores the tag",
    ):
        run_main(tmp_path)


def test_rotated_query_photo_is_refused(tmp_path):
    import extract_query_features

    write_noise_images(tmp_path / "images", 3)
    write_noise_images(tmp_path / "queries", 2, seed=3)
    rotate_tag(tmp_path / "queries" / "img_0.jpg", 8)
    setup_logging()
    with pytest.raises(
        StageError, match=r"scene s1: 1 photo\(s\) have an EXIF orientation .*queries/img_0.jpg \(orientation 8\)"
    ):
        extract_query_features.extract_query_features(
            "s1", tmp_path / "queries", tmp_path / "queries.h5", SfmOptions.from_config({}), tmp_path / "images"
        )
    assert not (tmp_path / "queries.h5").exists()


def test_upright_exif_tag_is_accepted(tmp_path):
    write_noise_images(tmp_path / "images", 2)
    rotate_tag(tmp_path / "images" / "img_0.jpg", 1)
    assert run_sfm.readable_images("s1", tmp_path / "images", ["img_0.jpg", "img_1.jpg"]) == ["img_0.jpg", "img_1.jpg"]


# ---- case 1: a mapping photo replaced under the same name ------------------


def test_replaced_photo_is_a_change(tiny_workflow, tmp_path, caplog):
    """A rerun used to log "continuing the previous model: 0 new image(s)" and
    keep the old photo's features and pose."""
    import shutil

    import pycolmap

    data = tiny_workflow / "results" / "tiny" / "data"
    photos = tmp_path / "images"
    photos.mkdir()
    names = run_sfm.list_images(data / "images")[:6]
    for name in names:
        shutil.copy(data / "images" / name, photos / name)
    logger = setup_logging()
    logger.propagate = True
    options = SfmOptions.from_config({"max_image_size": 400})
    out = tmp_path / "out"

    def run():
        caplog.clear()
        with caplog.at_level("INFO", logger="hybridmap"):
            # (no reference poses: the replaced photo no longer has the pose of its name)
            run_sfm.main(
                "grow", photos, out / "model", out / "database.db", options, intrinsics=data / "gt" / "intrinsics.txt"
            )
        return caplog.text

    assert "full reconstruction: no previous run" in run()
    assert "continuing the previous model: 0 new image(s)" in run()
    # Another photo of the scene (a query view) under the name of a mapping photo.
    query = data / "queries" / run_sfm.list_images(data / "queries")[0]
    shutil.copy(query, photos / names[2])
    text = run()
    assert f"full reconstruction: 1 image(s) changed content since the previous run: {names[2]}" in text
    with pycolmap.Database.open(out / "database.db") as db:
        image = next(img for img in db.read_all_images() if img.name == names[2])
        keypoints = db.read_keypoints(image.image_id)
    fresh = tmp_path / "fresh.db"
    run_sfm.extract_features(fresh, photos, [names[2]], options, 1, per_image_cameras=True)
    with pycolmap.Database.open(fresh) as db:
        assert np.array_equal(db.read_keypoints(db.read_all_images()[0].image_id), keypoints)


def test_state_without_content_hashes_rebuilds(tmp_path):
    import json

    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "images.bin").write_bytes(b"")
    (tmp_path / "database.db").write_bytes(b"")
    (tmp_path / "state.json").write_text(json.dumps({"fingerprint": "f", "images": ["a.jpg"]}))
    assert run_sfm.previous_state(tmp_path, "f", {"a.jpg": "0" * 64}, False) == (
        None,
        "previous run has no content hashes of its images",
    )
    (tmp_path / "state.json").write_text(json.dumps({"fingerprint": "f", "images": {"a.jpg": "0" * 64}}))
    assert run_sfm.previous_state(tmp_path, "f", {"a.jpg": "0" * 64, "b.jpg": "1" * 64}, False) == (
        ["a.jpg"],
        "previous run reusable",
    )


# ---- case 2 (alignment) and #13: Sim3 with orientations, residual thresholds


def random_rotation(rng):
    from text_formats import quaternion_to_rotation

    q = rng.normal(size=4)
    return quaternion_to_rotation(q / np.linalg.norm(q))


def test_sim3_from_poses_fixes_the_roll_about_collinear_centres():
    rng = np.random.default_rng(4)
    # Centres nearly on a line (x axis): the rotation about it is barely seen by centres.
    tgt = np.stack([np.linspace(-5, 5, 8), 1e-3 * rng.normal(size=8), 1e-3 * rng.normal(size=8)], axis=1)
    tgt_rotations = np.array([random_rotation(rng) for _ in tgt])
    s_true, R_true, t_true = 2.5, random_rotation(rng), np.array([1.0, -2.0, 0.5])
    src = (tgt - t_true) @ R_true / s_true  # x = R^T (y - t) / s
    src_rotations = tgt_rotations @ R_true  # Rsrc R^T = Rtgt
    src += 1e-3 * rng.normal(size=src.shape)  # noise, relatively larger than the off-line spread
    s, R, t = run_sfm.sim3_from_poses(src, tgt, src_rotations, tgt_rotations)
    angle = run_sfm.rotation_angles_deg(R[None], R_true[None])[0]
    assert angle < 0.05 and abs(s - s_true) < 1e-2 * s_true, (angle, s)
    _, R_centres, _ = run_sfm.sim3_from_poses(src, tgt)
    assert run_sfm.rotation_angles_deg(R_centres[None], R_true[None])[0] > 1.0  # centres alone: the roll is lost


@pytest.fixture
def tiny_model(tiny_workflow):
    import pycolmap

    data = tiny_workflow / "results" / "tiny"
    return pycolmap.Reconstruction(data / "sfm" / "model"), read_poses(data / "data" / "gt" / "poses.txt")


def test_alignment_with_orientations_is_exact_on_the_tiny_scene(tiny_model):
    rec, gt = tiny_model
    setup_logging()
    rms = run_sfm.align_to_reference("tiny", rec, gt, Path("gt/poses.txt"))
    angles = [
        run_sfm.rotation_angles_deg(img.cam_from_world().rotation.matrix()[None], gt[img.name].rotation()[None])[0]
        for img in rec.images.values()
        if img.has_pose
    ]
    assert max(angles) < 0.1 and rms < 1e-3 * 10, (angles, rms)


def test_alignment_residual_threshold_names_the_worst_images(tiny_model):
    from text_formats import Pose

    rec, gt = tiny_model
    name = sorted(img.name for img in rec.images.values() if img.has_pose)[3]
    moved = dict(gt)
    R = gt[name].rotation()
    moved[name] = Pose(gt[name].qvec, -R @ (gt[name].center() + np.array([3.0, 0.0, 0.0])))
    setup_logging()
    with pytest.raises(
        StageError,
        match=rf"scene tiny: the model does not fit reference_poses gt/poses.txt: RMS "
        rf"camera-centre residual .* of the cameras' extent .* \(sfm.max_alignment_error "
        rf"= 0.05\); worst: {name} ",
    ):
        run_sfm.align_to_reference("tiny", rec, moved, Path("gt/poses.txt"))


def test_alignment_rotation_threshold_names_the_worst_images(tiny_model):
    from text_formats import Pose, rotation_to_quaternion

    rec, gt = tiny_model
    name = sorted(img.name for img in rec.images.values() if img.has_pose)[1]
    turned = dict(gt)
    c, s = np.cos(np.radians(40)), np.sin(np.radians(40))
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ gt[name].rotation()
    turned[name] = Pose(rotation_to_quaternion(R), -R @ gt[name].center())
    setup_logging()
    with pytest.raises(
        StageError,
        match=rf"orientation residual up to .* deg after Sim3 alignment "
        rf"\(sfm.max_alignment_rotation_error = 5\); worst: {name} ",
    ):
        run_sfm.align_to_reference("tiny", rec, turned, Path("gt/poses.txt"))


def test_positions_only_reference_aligns_centres(tiny_model):
    from text_formats import Pose

    rec, gt = tiny_model
    positions = {name: Pose(np.array([1.0, 0, 0, 0]), -pose.center()) for name, pose in gt.items()}
    setup_logging()
    assert run_sfm.align_to_reference("tiny", rec, positions, Path("gps.txt")) < 0.05


def test_non_utf8_query_name_is_one_line_error(tmp_path):
    import h5py

    import evaluate

    with h5py.File(tmp_path / "queries.h5", "w") as f:
        f.create_dataset(
            "queries/name", data=np.array([b"ok.jpg", b"bad\xff.jpg"], dtype=object), dtype=h5py.string_dtype("ascii")
        )
    (tmp_path / "poses.txt").write_text("")
    (tmp_path / "gt.txt").write_text("ok.jpg 1 0 0 0 0 0 0\n")
    with pytest.raises(
        StageError, match=r"scene s1: .*queries.h5: /queries/name\[1\] is not UTF-8 text: b'bad\\xff.jpg'"
    ):
        evaluate.evaluate(
            "s1",
            tmp_path / "poses.txt",
            tmp_path / "gt.txt",
            tmp_path / "queries.h5",
            tmp_path / "l.csv",
            None,
            [[1, 1]],
        )
