"""Plugging in an existing COLMAP model instead of running SfM."""

import shutil

import h5py
import numpy as np
import pycolmap

from conftest import run_workflow


def test_existing_model_is_imported_and_exported(tiny_workflow, tmp_path):
    tiny = tiny_workflow / "results" / "tiny"
    text_model = tmp_path / "text-model"
    text_model.mkdir()
    pycolmap.Reconstruction(tiny / "sfm" / "model").write_text(text_model)  # text models work too
    config = {
        "scenes": {
            "plugged": {
                "images": str(tiny / "data" / "images"),
                "colmap_model": str(text_model),
                "database": str(tiny / "sfm" / "database.db"),
            }
        }
    }
    run_workflow(tmp_path, config, "results/plugged/scene.h5")
    with (
        h5py.File(tmp_path / "results" / "plugged" / "scene.h5", "r") as ours,
        h5py.File(tiny / "scene.h5", "r") as ref,
    ):
        for key in ("num_images", "num_points", "num_observations"):
            assert ours.attrs[key] == ref.attrs[key]
        assert (ours["tracks/descriptor"][()] == ref["tracks/descriptor"][()]).all()
    assert (tmp_path / "logs" / "import_colmap_model" / "plugged.log").is_file()
    assert not (tmp_path / "logs" / "sfm").exists(), "SfM must not run for a plugged-in model"


def test_model_from_another_database_is_refused(tiny_workflow, tmp_path):
    """Keypoints and descriptors come from the database; a database whose
    keypoints are not the model's (another extraction) must not be exported."""
    tiny = tiny_workflow / "results" / "tiny"
    database = tmp_path / "other.db"
    shutil.copy(tiny / "sfm" / "database.db", database)
    with pycolmap.Database.open(database) as db:
        for image in db.read_all_images():
            keypoints = np.asarray(db.read_keypoints(image.image_id)).copy()
            keypoints[:, :2] += 3.0
            db.update_keypoints(image.image_id, keypoints)
    config = {
        "scenes": {
            "plugged": {
                "images": str(tiny / "data" / "images"),
                "colmap_model": str(tiny / "sfm" / "model"),
                "database": str(database),
            }
        }
    }
    result = run_workflow(tmp_path, config, "results/plugged/scene.h5", check=False)
    assert result.returncode != 0
    log = (tmp_path / "logs" / "export_scene" / "plugged.log").read_text()
    assert "the model was not made from this database" in log and "scene plugged" in log
    assert not (tmp_path / "results" / "plugged" / "scene.h5").exists()
