"""The Python API (python/hybridmap): results equal the `localize` binary's on
the tiny synthetic scene's queries, option defaults equal the schema's,
feature extraction equals the workflow's, and bad input fails with a reason."""

import concurrent.futures
import math
import pydoc
import shutil

import numpy as np
import pytest

import hybridmap
from config_defaults import block_defaults
from hybridmap.api import iter_queries, option_keys


@pytest.fixture(scope="module")
def tiny(tiny_workflow):
    return tiny_workflow / "results" / "tiny"


@pytest.fixture(scope="module")
def vocabulary(tiny_workflow):
    """The workflow's shared vocabulary (vocabulary.policy shared, the default)."""
    return tiny_workflow / "results" / "_shared" / "vocabulary.h5"


@pytest.fixture(scope="module")
def tiny_map(tiny, vocabulary):
    return hybridmap.Map.open(tiny / "map.h5", vocabulary=vocabulary)


def read_poses(path):
    poses = {}
    for line in path.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        name, *values = line.split()
        poses[name] = np.array([float(v) for v in values])
    return poses


def read_csv(path):
    import csv

    with open(path) as handle:
        return {row["name"]: row for row in csv.DictReader(handle)}


def test_results_equal_the_localize_binary(tiny, tiny_map):
    poses, rows = read_poses(tiny / "poses.txt"), read_csv(tiny / "localization.csv")
    queries = list(iter_queries(tiny / "queries.h5"))
    assert queries and any(r["registered"] == "1" for r in rows.values())
    for index, name, camera, keypoints, descriptors in queries:
        result = tiny_map.localize(keypoints, descriptors, camera, index=index, name=name)
        row = rows[name]
        assert result.registered == (row["registered"] == "1"), name
        assert result.num_features == int(row["features"])
        assert result.num_unique_matches == int(row["unique_matches"])
        assert result.num_multi_matches == int(row["multi_matches"])
        assert result.num_inliers == int(row["inliers"])
        assert result.num_unique_inliers == int(row["unique_inliers"]) <= result.num_inliers
        assert result.num_ransac_iterations == int(row["ransac_iterations"])
        assert result.rejection == row["rejection"], name
        assert bool(result.rejection) == (not result.registered and not result.error), name
        if result.registered:
            expected = poses[name]
            got = np.concatenate([result.cam_from_world.qvec, result.cam_from_world.tvec])
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
            assert len(result.inliers) == result.num_inliers
            # Inliers reproject within the RANSAC threshold (known camera, PINHOLE here).
            if camera.model == "PINHOLE":
                fx, fy, cx, cy = camera.params
                cam = result.inliers.points3D @ result.cam_from_world.rotation.T + result.cam_from_world.tvec
                projected = np.stack([fx * cam[:, 0] / cam[:, 2] + cx, fy * cam[:, 1] / cam[:, 2] + cy], axis=1)
                error = np.linalg.norm(projected - result.inliers.keypoints, axis=1)
                assert np.median(error) < block_defaults("localization")["inlier_threshold"]
        assert set(result.timings) == {"words", "matching", "ransac", "refinement", "total"}


def test_concurrent_calls_give_the_same_results(tiny, tiny_map):
    queries = list(iter_queries(tiny / "queries.h5"))
    expected = [tiny_map.localize(kp, d, cam, index=q) for q, _, cam, kp, d in queries]
    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda args: tiny_map.localize(args[3], args[4], args[2], index=args[0]), queries * 4))
    for k, result in enumerate(results):
        want = expected[k % len(expected)]
        assert result.registered == want.registered and result.num_inliers == want.num_inliers
        np.testing.assert_array_equal(result.cam_from_world.tvec, want.cam_from_world.tvec)


def test_option_defaults_are_the_schemas():
    options = hybridmap.LocalizationOptions()
    defaults = {
        **block_defaults("localization"),
        **{f"vocabulary_{k}": block_defaults("vocabulary")[k] for k in ("trees", "seed")},
    }
    assert sorted(defaults) == option_keys()
    for key, value in defaults.items():
        got = getattr(options, key)
        if isinstance(value, float):
            assert math.isclose(got, value, rel_tol=1e-12), key
        else:
            assert got == value, key


def test_options_from_config_and_errors(tiny, tiny_map):
    options = hybridmap.localization_options({"min_num_inliers": 5000}, {"trees": 16})
    assert options.min_num_inliers == 5000 and options.vocabulary_trees == 16
    q, name, camera, kp, d = next(iter_queries(tiny / "queries.h5"))
    assert not tiny_map.localize(kp, d, camera, options=options, index=q).registered
    refused = tiny_map.localize(kp, d, camera, options={"min_num_inliers": 5000}, index=q)
    # RANSAC's bound follows min_num_inliers, so it may stop before any model ("ransac: no pose").
    assert not refused.registered and refused.rejection.startswith(("inliers: ", "ransac: no pose"))
    assert refused.to_dict()["rejection"] == refused.rejection
    with pytest.raises(ValueError, match="unknown localization options"):
        hybridmap.localization_options(ratio_tset=0.8)
    with pytest.raises(ValueError, match="ratio_test"):
        hybridmap.localization_options(ratio_test=-1.0)
    with pytest.raises(ValueError, match="mode"):
        hybridmap.localization_options(mode="nearest")


def test_bad_features_fail_with_a_reason(tiny, tiny_map):
    q, name, camera, kp, d = next(iter_queries(tiny / "queries.h5"))
    with pytest.raises(ValueError, match="128 columns"):
        tiny_map.localize(kp, d[:, :64], camera)
    with pytest.raises(ValueError, match="keypoints but"):
        tiny_map.localize(kp[:-1], d, camera)
    with pytest.raises(ValueError, match=r"shape \[N, 2\]"):
        tiny_map.localize(np.zeros((len(d), 3)), d, camera)
    bad = kp.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        tiny_map.localize(bad, d, camera)
    with pytest.raises(ValueError, match="not normalised floats"):
        tiny_map.localize(kp, d / 255.0, camera)
    empty = tiny_map.localize(np.zeros((0, 2)), np.zeros((0, 128), np.uint8), camera)
    assert not empty.registered and empty.error == "no features" and empty.rejection == ""
    unusable = tiny_map.localize(kp, d, hybridmap.Camera("FISHEYE_9000", 400, 300, (1.0,)))
    assert not unusable.registered and "unusable camera" in unusable.error
    # Without a camera: guessed from the keypoints' extent (focal estimated).
    guessed = tiny_map.localize(kp, d)
    assert not guessed.focal_known


def test_open_validates(tiny, vocabulary, tmp_path):
    with pytest.raises(hybridmap.InputError, match="does not exist"):
        hybridmap.Map.open(tmp_path / "missing.h5")
    garbage = tmp_path / "garbage.h5"
    garbage.write_bytes(b"not an hdf5 file" * 10)
    with pytest.raises(ValueError, match="garbage.h5"):
        hybridmap.Map.open(garbage, vocabulary=vocabulary)
    with pytest.raises(ValueError, match="vocabulary"):
        hybridmap.Map.open(tiny / "map.h5", vocabulary=tiny / "scene.h5")
    # A published copy finds its vocabulary next to it.
    (tmp_path / "tiny").mkdir()
    shutil.copy(tiny / "map.h5", tmp_path / "tiny" / "v1.h5")
    shutil.copy(vocabulary, tmp_path / "tiny" / "vocabulary.h5")
    (tmp_path / "tiny" / "current").symlink_to("v1.h5")
    opened = hybridmap.Map.open(tmp_path / "tiny" / "current")
    assert opened.version == "v1" and opened.num_full_points > 0
    view = opened.top_down()
    assert len(view["full"]) == opened.num_full_points and len(view["cameras"]["centres"]) == opened.num_images


def test_extract_features_equals_the_workflow(tiny, tmp_path):
    import pycolmap

    queries = {name: (kp, d) for _, name, _, kp, d in iter_queries(tiny / "queries.h5")}
    folder = tiny / "data" / "queries"
    name = sorted(queries)[0]
    features = hybridmap.extract_features(folder / name)
    np.testing.assert_array_equal(features.keypoints, queries[name][0])
    np.testing.assert_array_equal(features.descriptors, queries[name][1])
    assert features.camera.source == "guessed" and features.camera.params[0] == 1.2 * max(
        features.width, features.height
    )
    # Downscaled (larger side over max_image_size): as COLMAP's extractor on the file.
    options = pycolmap.FeatureExtractionOptions()
    options.max_image_size = 256
    options.use_gpu = False
    database = tmp_path / "db.db"
    pycolmap.extract_features(
        database, folder, image_names=[name], extraction_options=options, device=pycolmap.Device.cpu
    )
    with pycolmap.Database.open(database) as db:
        image = db.read_all_images()[0]
        keypoints = db.read_keypoints(image.image_id).reshape(-1, 6)[:, :2]
        descriptors = np.asarray(db.read_descriptors(image.image_id).data).reshape(-1, 128)
    small = hybridmap.extract_features((folder / name).read_bytes(), max_image_size=256)
    np.testing.assert_allclose(small.keypoints, keypoints, atol=1e-4)
    np.testing.assert_array_equal(small.descriptors, descriptors)
    with pytest.raises(ValueError, match="not a JPEG or PNG"):
        hybridmap.extract_features(b"GIF89a not really")
    with pytest.raises(ValueError, match="too large"):
        hybridmap.extract_features(folder / name, max_pixels=1000)


def test_help_is_useful():
    text = pydoc.render_doc(hybridmap.Map, renderer=pydoc.plaintext)
    for word in ("localize", "keypoints", "descriptors", "camera", "Raises"):
        assert word in text
    assert "ratio_test" in pydoc.render_doc(hybridmap.LocalizationOptions, renderer=pydoc.plaintext)
    assert "max_image_size" in pydoc.render_doc(hybridmap.extract_features, renderer=pydoc.plaintext)
