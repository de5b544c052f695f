"""The same config mechanism on real photos (skips when ../shared/data is absent)."""

import json

import h5py
import numpy as np
import pycolmap

from conftest import SHARED_DATA, requires_shared_data, run_workflow
from text_formats import read_poses

FOUNTAIN = SHARED_DATA / "strecha-fountain-P11"


@requires_shared_data("strecha-fountain-P11")
def test_fountain_with_held_out_queries(tmp_path):
    # Every third image held out as a query (the split documented in the README).
    names = sorted(p.name for p in (FOUNTAIN / "images").iterdir())
    queries = names[2::3]
    (tmp_path / "fountain-queries.txt").write_text("\n".join(queries) + "\n")
    config = {
        "scenes": {
            "fountain": {
                "images": str(FOUNTAIN / "images"),
                "queries": "fountain-queries.txt",  # relative to the working directory
                "intrinsics": str(FOUNTAIN / "gt" / "intrinsics.txt"),
                "reference_poses": str(FOUNTAIN / "gt" / "poses.txt"),
                "ground_truth": str(FOUNTAIN / "gt" / "poses.txt"),
            }
        },
        "sfm": {"max_image_size": 800},
    }
    run_workflow(tmp_path, config)
    results = tmp_path / "results" / "fountain"
    rec = pycolmap.Reconstruction(results / "sfm" / "model")
    registered = {img.name for img in rec.images.values() if img.has_pose}
    assert registered == set(names) - set(queries)
    gt = read_poses(FOUNTAIN / "gt" / "poses.txt")
    errors = [np.linalg.norm(img.projection_center() - gt[img.name].center()) for img in rec.images.values()]
    assert np.median(errors) < 0.05, errors  # metres; the scene is ~10 m across
    with h5py.File(results / "queries.h5", "r") as f:
        assert [n.decode() for n in f["queries/name"][()]] == queries
    with h5py.File(results / "scene.h5", "r") as f:
        assert f.attrs["num_points"] == rec.num_points3D() > 1000
    # Localized against a hybrid map at the defaults (shared vocabulary, 1.5% of the uncompressed bytes).
    result = json.loads((results / "eval.json").read_text())
    assert result["registered"] == len(queries), result
    assert result["position_error"]["p50"] < 0.1 and result["rotation_error_deg"]["p50"] < 1.0, result
