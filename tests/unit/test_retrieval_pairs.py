"""Pairs by retrieval (workflow/lib/retrieval_pairs.py) on a generated COLMAP
database, and the `auto` matcher's switch (run_sfm.SfmOptions)."""

import numpy as np
import pycolmap
import pytest

from config_defaults import block_defaults
from retrieval_pairs import RetrievalIndex, RetrievalOptions, build_vocabulary, retrieval_pairs
from run_sfm import SfmOptions

NUM_IMAGES = 30
FEATURES_PER_IMAGE = 400
STRIDE = 100  # image i sees scene features [i * STRIDE, i * STRIDE + FEATURES_PER_IMAGE)


def sequence_database(path, seed=0):
    """A photo sequence: each image sees a window of a long strip of scene
    features, so image i shares 3/4 of its features with i +- 1, 1/2 with
    i +- 2, 1/4 with i +- 3 and none further; descriptors are the feature's
    plus noise. Images are written in shuffled order (ids are not names)."""
    rng = np.random.default_rng(seed)
    scene = rng.integers(0, 256, size=(STRIDE * (NUM_IMAGES - 1) + FEATURES_PER_IMAGE, 128))
    order = rng.permutation(NUM_IMAGES)
    with pycolmap.Database.open(path) as db:
        camera_id = db.write_camera(
            pycolmap.Camera(model="SIMPLE_PINHOLE", width=640, height=480, params=[500, 320, 240])
        )
        for i in order:
            image_id = db.write_image(pycolmap.Image(name=f"seq_{i:03d}.jpg", camera_id=camera_id))
            seen = scene[i * STRIDE : i * STRIDE + FEATURES_PER_IMAGE]
            noisy = np.clip(seen + rng.normal(0, 4, size=seen.shape), 0, 255).astype(np.uint8)
            db.write_keypoints(image_id, rng.uniform(0, 480, size=(len(noisy), 2)).astype(np.float32))
            db.write_descriptors(image_id, pycolmap.FeatureDescriptors(pycolmap.FeatureExtractorType.SIFT, noisy))


def sequence_index(tmp_path, vocabulary_size):
    path = tmp_path / "sequence.db"
    sequence_database(path)
    with pycolmap.Database.open(path) as db:
        images = sorted(((image.image_id, image.name) for image in db.read_all_images()), key=lambda i: i[1])
        index = RetrievalIndex.empty(build_vocabulary(db, [i for i, _ in images], vocabulary_size, seed=0))
        index.add_images(db, images)
    return index


def partners(pairs):
    by_image = {}
    for a, b in pairs:
        by_image.setdefault(a, set()).add(b)
        by_image.setdefault(b, set()).add(a)
    return by_image


@pytest.fixture(scope="module")
def index(tmp_path_factory):
    return sequence_index(tmp_path_factory.mktemp("retrieval"), block_defaults("sfm")["retrieval_vocabulary_size"])


def test_pairs_are_each_images_top_k_once(index):
    k = 4
    pairs = retrieval_pairs(index, k)
    assert len(pairs) == len(set(pairs)), "a pair is listed twice"
    assert all(a < b for a, b in pairs), "pairs are (lower name, higher name), no self pairs"
    assert len(pairs) <= NUM_IMAGES * k
    # Each image's own query contributed at most k partners: the pair list is
    # the union of per-image top-k lists, so an image has at most k partners
    # that did not also rank it among their own k.
    ranked = retrieval_pairs_by_query(index, k)
    assert all(len(found) <= k for found in ranked.values())
    assert set(pairs) == {(min(a, b), max(a, b)) for a, found in ranked.items() for b in found}


def retrieval_pairs_by_query(index, k):
    """Each image's own top-k, via the one-new-image path (new x old)."""
    result = {}
    for name in index.names:
        result[name] = {b if a == name else a for a, b in retrieval_pairs(index, k, new_names=[name])}
    return result


def test_true_neighbours_of_a_sequence_rank_first(index):
    # k = 2: every image's partners are its sequence neighbours (i - 1 and
    # i + 1; i + 1 and i + 2 at the start), which share the most features.
    found = retrieval_pairs_by_query(index, 2)
    for i in range(NUM_IMAGES):
        expected = {i - 1, i + 1} if 0 < i < NUM_IMAGES - 1 else ({1, 2} if i == 0 else {i - 1, i - 2})
        assert found[f"seq_{i:03d}.jpg"] == {f"seq_{j:03d}.jpg" for j in expected}, i
    # With k = the number of images that share a feature with it (|i - j| <= 3),
    # an image's partners are exactly those.
    ranked = {k: retrieval_pairs_by_query(index, k) for k in (3, 4, 5, 6)}
    for i in range(NUM_IMAGES):
        truth = {f"seq_{j:03d}.jpg" for j in range(max(0, i - 3), min(NUM_IMAGES, i + 4)) if j != i}
        assert ranked[len(truth)][f"seq_{i:03d}.jpg"] == truth, i


def test_pairs_for_new_images_involve_a_new_image(index):
    new = index.names[10:13]
    pairs = retrieval_pairs(index, 3, new_names=new, new_exhaustive_max=100)
    assert all(a in new or b in new for a, b in pairs)
    old_partners = [(a, b) for a, b in pairs if (a in new) != (b in new)]
    assert len(old_partners) <= 3 * len(new)
    assert {(new[0], new[1]), (new[0], new[2]), (new[1], new[2])} <= set(pairs)  # new x new, all of them


def test_vocabulary_and_pairs_are_deterministic(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = sequence_index(tmp_path / "a", 64)
    second = sequence_index(tmp_path / "b", 64)
    assert np.array_equal(first.vocabulary.top, second.vocabulary.top)
    assert retrieval_pairs(first, 3) == retrieval_pairs(second, 3)


def test_auto_matcher_switches_at_the_documented_image_count():
    options = SfmOptions.from_config({})
    assert options.matcher == "auto"
    threshold = options.exhaustive_max_images
    assert options.resolved_matcher(threshold) == "exhaustive"
    assert options.resolved_matcher(threshold + 1) == "retrieval"
    assert SfmOptions.from_config({"matcher": "exhaustive"}).resolved_matcher(10 * threshold) == "exhaustive"


def test_index_is_kept_for_adding_photos(index, tmp_path):
    options = RetrievalOptions(neighbours=4, vocabulary_size=block_defaults("sfm")["retrieval_vocabulary_size"], seed=0)
    index.save(tmp_path / "retrieval.npz", options)
    loaded = RetrievalIndex.load(tmp_path / "retrieval.npz", options)
    assert loaded.names == index.names
    assert np.array_equal(loaded.counts, index.counts)
    assert retrieval_pairs(loaded, 4) == retrieval_pairs(index, 4)
    # Another vocabulary size or seed: retrained, not reused.
    assert RetrievalIndex.load(tmp_path / "retrieval.npz", RetrievalOptions(4, 64, 0)) is None
    assert RetrievalIndex.load(tmp_path / "retrieval.npz", RetrievalOptions(4, options.vocabulary_size, 1)) is None
    assert RetrievalIndex.load(tmp_path / "missing.npz", options) is None


def test_large_sets_get_the_large_set_feature_limit():
    options = SfmOptions.from_config({})
    threshold = options.exhaustive_max_images
    assert options.resolved_max_num_features(threshold) == options.max_num_features == 8192
    assert options.resolved_max_num_features(threshold + 1) == options.large_set_max_num_features == 4096
    # A lower max_num_features holds for large sets too; raising needs both keys.
    assert SfmOptions.from_config({"max_num_features": 2048}).resolved_max_num_features(10 * threshold) == 2048
    both = SfmOptions.from_config({"large_set_max_num_features": 8192})
    assert both.resolved_max_num_features(10 * threshold) == 8192
