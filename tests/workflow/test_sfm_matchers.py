"""SfM matchers and mappers on the tiny synthetic scene: retrieval pairs (also
when adding photos), spatial without GPS, the global mapper."""

import shutil
import sqlite3

import numpy as np
import pycolmap
from PIL import Image

from conftest import TINY_SYNTHETIC, run_workflow
from run_sfm import list_images
from text_formats import read_poses


def matched_pairs(database) -> set[tuple[str, str]]:
    """Image name pairs that have matches in a COLMAP database."""
    with pycolmap.Database.open(database) as db:
        names = {image.image_id: image.name for image in db.read_all_images()}
        pair_ids, _ = db.read_all_matches()
    return {tuple(sorted(names[i] for i in pycolmap.pair_id_to_image_pair(pair_id))) for pair_id in pair_ids}


def photo_scene(tiny_workflow, tmp_path, names=None, **sources):
    """A photo scene of (some of) the tiny scene's mapping photos, with its ground truth."""
    data = tiny_workflow / "results" / "tiny" / "data"
    photos = tmp_path / "photos"
    photos.mkdir(exist_ok=True)
    for name in names if names is not None else list_images(data / "images"):
        shutil.copy(data / "images" / name, photos / name)
    return {
        "images": "photos",
        "intrinsics": str(data / "gt" / "intrinsics.txt"),
        "reference_poses": str(data / "gt" / "poses.txt"),
        **sources,
    }


def test_adding_photos_by_retrieval_matches_only_new_neighbour_pairs(tiny_workflow, tmp_path):
    data = tiny_workflow / "results" / "tiny" / "data"
    all_names = list_images(data / "images")
    first, added = all_names[:-2], all_names[-2:]
    k = 3
    # auto above its threshold (lowered to 4 images for the tiny scene) is retrieval.
    config = {
        "scenes": {"grow": photo_scene(tiny_workflow, tmp_path, first)},
        "sfm": {"max_image_size": 640, "matcher": "auto", "exhaustive_max_images": 4, "retrieval_neighbours": k},
    }
    target = "results/grow/sfm/model"
    database = tmp_path / "results" / "grow" / "sfm" / "database.db"
    run_workflow(tmp_path, config, target)
    log = tmp_path / "logs" / "sfm" / "grow.log"
    assert "matching features (retrieval; auto: 6 images, exhaustive up to 4)" in log.read_text()
    before = matched_pairs(database)
    assert 0 < len(before) <= len(first) * k

    for name in added:
        shutil.copy(data / "images" / name, tmp_path / "photos" / name)
    run_workflow(tmp_path, config, target)
    assert "continuing the previous model: 2 new image(s)" in log.read_text()
    after = matched_pairs(database)
    new_pairs = after - before
    assert before <= after
    assert all(set(pair) & set(added) for pair in new_pairs), "a pair of old photos was matched again"
    # Each new photo with its k best-ranked old photos, plus the new pair.
    assert len(new_pairs) == len(added) * k + 1, sorted(new_pairs)
    assert tuple(added) in new_pairs
    assert "retrieval: 7 pairs (2 new image(s), top 3 per image; exhaustive would be 13)" in log.read_text()
    rec = pycolmap.Reconstruction(tmp_path / target)
    assert rec.num_reg_images() == len(all_names)


def test_global_mapper_registers_and_aligns(tiny_workflow, tmp_path):
    config = {
        "scenes": {"glob": photo_scene(tiny_workflow, tmp_path)},
        "sfm": {"max_image_size": 640, "mapper": "global"},
    }
    target = "results/glob/sfm/model"
    run_workflow(tmp_path, config, target)
    log = (tmp_path / "logs" / "sfm" / "glob.log").read_text()
    assert "global mapping with fixed intrinsics" in log
    rec = pycolmap.Reconstruction(tmp_path / target)
    assert rec.num_reg_images() == TINY_SYNTHETIC["num_mapping"]
    data = tiny_workflow / "results" / "tiny" / "data"
    gt = read_poses(data / "gt" / "poses.txt")
    centres = np.array([gt[image.name].center() for image in rec.images.values()])
    extent = max(np.linalg.norm(a - b) for a in centres for b in centres)
    errors = [np.linalg.norm(image.projection_center() - gt[image.name].center()) for image in rec.images.values()]
    assert max(errors) < 0.01 * extent, (max(errors), extent)
    # The known cameras were kept as given.
    cameras = {image.name: rec.cameras[image.camera_id] for image in rec.images.values()}
    known = {line.split()[0]: line.split() for line in (data / "gt" / "intrinsics.txt").read_text().splitlines()}
    for name, camera in cameras.items():
        assert np.allclose(camera.params, [float(v) for v in known[name][4:]]), name


def test_spatial_without_gps_fails_naming_the_photos(tiny_workflow, tmp_path):
    config = {
        "scenes": {"nogps": photo_scene(tiny_workflow, tmp_path)},
        "sfm": {"max_image_size": 640, "matcher": "spatial"},
    }
    result = run_workflow(tmp_path, config, "results/nogps/sfm/model", check=False)
    assert result.returncode != 0
    log = (tmp_path / "logs" / "sfm" / "nogps.log").read_text()
    assert "sfm.matcher spatial pairs images by their EXIF GPS position, but 8 of 8 image(s) carry none" in log
    assert "map_000.jpg" in log


def write_gps(path, latitude: float, longitude: float) -> None:
    """Re-saves a JPEG with an EXIF GPS position (degrees north / east, 400 m up)."""

    def dms(value):
        minutes, seconds = divmod(abs(value) * 3600, 60)
        degrees, minutes = divmod(minutes, 60)
        return (float(degrees), float(minutes), float(seconds))

    with Image.open(path) as image:
        image.load()
        exif = Image.Exif()
        # COLMAP takes a position only with the altitude (tags 5, 6) too.
        exif[0x8825] = {1: "N", 2: dms(latitude), 3: "E", 4: dms(longitude), 5: 0, 6: 400.0}
        image.save(path, exif=exif, quality=95)


def test_spatial_matches_gps_neighbours(tiny_workflow, tmp_path):
    scene = photo_scene(tiny_workflow, tmp_path)
    data = tiny_workflow / "results" / "tiny" / "data"
    gt = read_poses(data / "gt" / "poses.txt")
    names = list_images(tmp_path / "photos")
    # Camera centres (scene units ~ metres) as small offsets from a point in Lausanne.
    positions = {name: gt[name].center() for name in names}
    for name, (x, y, _) in positions.items():
        write_gps(tmp_path / "photos" / name, 46.52 + y * 1e-5, 6.57 + x * 1e-5)
    k = 2
    config = {"scenes": {"gps": scene}, "sfm": {"max_image_size": 640, "matcher": "spatial", "spatial_neighbours": k}}
    run_workflow(tmp_path, config, "results/gps/sfm/model")
    pairs = matched_pairs(tmp_path / "results" / "gps" / "sfm" / "database.db")
    assert 0 < len(pairs) <= len(names) * k < len(names) * (len(names) - 1) // 2
    # Each photo is paired with its nearest photo by GPS (east-north metres).
    metres = {name: np.array([x * np.cos(np.radians(46.52)), y]) for name, (x, y, _) in positions.items()}
    for name in names:
        nearest = min((n for n in names if n != name), key=lambda n: np.linalg.norm(metres[n] - metres[name]))
        assert tuple(sorted((name, nearest))) in pairs, name


def database_rows(database, table: str) -> list:
    """A COLMAP database table's rows, by their first column."""
    with sqlite3.connect(database) as db:
        return db.execute(f"SELECT * FROM {table} ORDER BY 1").fetchall()


def test_sfm_repeats_exactly(tiny_workflow, tmp_path):
    """Two SfM runs of the same photos on 2 threads give the same database and
    model: images get their ids in name order (not in the order the
    extraction threads finish), every pair's verification RANSAC is seeded,
    and the mapper runs on sfm.mapping_threads (1)."""
    runs = []
    for run in ("first", "second"):
        workdir = tmp_path / run
        workdir.mkdir()
        config = {"scenes": {"again": photo_scene(tiny_workflow, workdir)}, "sfm": {"max_image_size": 640}}
        run_workflow(workdir, config, "results/again/sfm/model")
        runs.append(workdir / "results" / "again" / "sfm")
    names = [name for _, name, *_ in database_rows(runs[0] / "database.db", "images")]
    assert names == sorted(names), "image ids do not follow the names"
    for table in ("cameras", "images", "keypoints", "descriptors", "matches", "two_view_geometries"):
        assert database_rows(runs[0] / "database.db", table) == database_rows(runs[1] / "database.db", table), table
    first, second = (pycolmap.Reconstruction(run / "model") for run in runs)
    assert first.num_reg_images() == second.num_reg_images() == len(names)
    assert sorted(first.points3D) == sorted(second.points3D)
    for point_id, point in first.points3D.items():
        np.testing.assert_array_equal(point.xyz, second.points3D[point_id].xyz)
