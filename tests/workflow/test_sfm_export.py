"""End to end on the tiny synthetic scene: render -> SfM -> scene.h5 + queries.h5."""

import json

import h5py
import numpy as np
import pycolmap
import pytest

from conftest import TINY_SYNTHETIC, read_logs
from h5layout import read_strings
from text_formats import read_intrinsics, read_poses


@pytest.fixture(scope="module")
def tiny(tiny_workflow):
    return tiny_workflow / "results" / "tiny"


def test_outputs_exist(tiny):
    for path in [
        "sfm/model/cameras.bin",
        "sfm/model/images.bin",
        "sfm/model/points3D.bin",
        "sfm/database.db",
        "scene.h5",
        "queries.h5",
    ]:
        assert (tiny / path).is_file(), path
    assert not list(tiny.rglob("*.tmp")), "temporary files left behind"


def test_mapping_images_registered_and_aligned(tiny):
    rec = pycolmap.Reconstruction(tiny / "sfm" / "model")
    gt = read_poses(tiny / "data" / "gt" / "poses.txt")
    extent = json.loads((tiny / "data" / "gt" / "scene.json").read_text())["extent"]
    assert rec.num_reg_images() >= 0.9 * TINY_SYNTHETIC["num_mapping"]
    errors = [
        np.linalg.norm(img.projection_center() - gt[img.name].center()) for img in rec.images.values() if img.has_pose
    ]
    # The model is Sim3-aligned to the mapping images' ground truth by the sfm rule.
    assert max(errors) < 0.01 * extent, (max(errors), extent)
    assert not any(img.name.startswith("query") for img in rec.images.values()), "queries must not enter the map"


def test_scene_h5_matches_colmap_model(tiny):
    rec = pycolmap.Reconstruction(tiny / "sfm" / "model")
    with h5py.File(tiny / "scene.h5", "r") as f:
        assert f.attrs["format_version"] == 1
        assert f["points/xyz"].shape == (rec.num_points3D(), 3)
        assert f["tracks/offsets"][-1] == rec.compute_num_observations()
        assert f["tracks/descriptor"].shape == (rec.compute_num_observations(), 128)
        assert f["tracks/descriptor"].dtype == np.uint8
        names = read_strings(f["images"], "name")
        assert sorted(names) == sorted(img.name for img in rec.images.values() if img.has_pose)
        # Spot-check one point: position, observing images and keypoints agree with the model.
        row = len(f["points/point3D_id"]) // 2
        point = rec.points3D[int(f["points/point3D_id"][row])]
        assert np.allclose(f["points/xyz"][row], point.xyz)
        start, end = f["tracks/offsets"][row], f["tracks/offsets"][row + 1]
        observed = sorted(names[i] for i in f["tracks/image_index"][start:end])
        assert observed == sorted(rec.images[el.image_id].name for el in point.track.elements)
        index = int(f["tracks/image_index"][start])
        image = next(img for img in rec.images.values() if img.name == names[index])
        p2d = int(f["tracks/point2D_index"][start])
        assert np.allclose(f["tracks/keypoint"][start], image.points2D[p2d].xy, atol=1e-3)
        # Poses are stored as cam_from_world (w, x, y, z): they must reproject the point.
        q, t = f["images/qvec"][index], f["images/tvec"][index]
        rigid = pycolmap.Rigid3d(pycolmap.Rotation3d(np.roll(q, -1)), t)
        assert np.allclose(rigid * point.xyz, image.cam_from_world() * point.xyz, atol=1e-9)


def test_queries_h5(tiny):
    known = read_intrinsics(tiny / "data" / "gt" / "intrinsics.txt")
    with h5py.File(tiny / "queries.h5", "r") as f:
        names = read_strings(f["queries"], "name")
        assert len(names) == TINY_SYNTHETIC["num_queries"]
        assert read_strings(f["queries"], "camera_source") == ["known"] * len(names)
        offsets = f["features/offsets"][()]
        assert offsets[-1] == f["features/descriptor"].shape[0] == f["features/keypoint"].shape[0]
        assert np.all(np.diff(offsets) > 100), "each query should have features"
        for row, name in enumerate(names):
            assert f["queries/camera_model"][row].decode() == known[name].model
            count = f["queries/camera_num_params"][row]
            assert np.allclose(f["queries/camera_params"][row, :count], known[name].params)
            keypoints = f["features/keypoint"][offsets[row] : offsets[row + 1]]
            assert keypoints[:, 0].max() <= known[name].width and keypoints[:, 1].max() <= known[name].height


def test_logs_report_progress(tiny_workflow):
    logs = read_logs(tiny_workflow)
    assert "Processed file [" in logs, "feature extraction progress missing from logs"
    assert "images registered" in logs


def test_second_run_does_nothing(tiny_workflow):
    from conftest import run_workflow, tiny_config

    result = run_workflow(tiny_workflow, tiny_config(), "-n", config_name="rerun-config.yaml")
    assert "Nothing to be done" in result.stdout + result.stderr
