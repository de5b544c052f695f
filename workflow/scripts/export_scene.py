"""Export a COLMAP model and its database to scene.h5 (schemas/scene_h5.md).

Only registered images are exported. Each observation carries its keypoint
position and its SIFT descriptor, both from the database (the model's 2D
points are the database's keypoints; the first observation of each image is
checked against the model, so a model from another database is refused).
"""

import argparse
import time
from pathlib import Path

import h5py
import numpy as np

from h5layout import SCENE_FORMAT_VERSION, padded_params, write_strings, csr_offsets
from stage_io import StageError, atomic_output, get_logger, run_stage, setup_logging

DESCRIPTOR_ROW = np.dtype((np.void, 128))


def read_model(scene: str, model_dir: Path):
    import pycolmap

    if not model_dir.is_dir():
        raise StageError(f"scene {scene}: COLMAP model folder {model_dir} does not exist")
    try:
        return pycolmap.Reconstruction(model_dir)
    except Exception as err:  # pycolmap raises ValueError/RuntimeError for bad models
        raise StageError(f"scene {scene}: cannot read COLMAP model {model_dir}: {err}") from err


def image_features(scene: str, db, database: Path, image_id: int) -> tuple[np.ndarray, np.ndarray]:
    """The keypoints ([n, >= 2], x y first) and SIFT descriptors (uint8
    [n, 128]) of one image in the database, checked."""
    if not db.exists_keypoints(image_id) or not db.exists_descriptors(image_id):
        raise StageError(f"scene {scene}: database {database} has no keypoints or descriptors for image id {image_id}")
    keypoints = np.asarray(db.read_keypoints(image_id))
    descriptors = np.asarray(db.read_descriptors(image_id).data)
    if descriptors.ndim != 2 or descriptors.shape[1] != 128 or descriptors.dtype != np.uint8:
        raise StageError(
            f"scene {scene}: database {database}: descriptors of image id {image_id} are "
            f"{descriptors.dtype} {descriptors.shape}, expected uint8 [n, 128] SIFT"
        )
    if keypoints.ndim != 2 or keypoints.shape[1] < 2:
        raise StageError(
            f"scene {scene}: database {database}: keypoints of image id {image_id} have shape {keypoints.shape}"
        )
    return keypoints, descriptors


def check_keypoints(scene, model_dir, database, image, indices, keypoints, num_descriptors):
    """The database's keypoints of `image` are the model's: every observed
    index exists, and the first observation's position agrees (a model from
    another database fails here instead of exporting wrong keypoints)."""
    largest = int(indices.max())
    if largest >= min(len(keypoints), num_descriptors):
        raise StageError(
            f"scene {scene}: model {model_dir} image {image.name!r} observes keypoint {largest}, but "
            f"database {database} has {len(keypoints)} keypoints and {num_descriptors} descriptors for it"
        )
    first = int(indices[0])
    model_xy = np.asarray(image.point2D(first).xy)
    if np.abs(keypoints[first, :2] - model_xy).max() > 1e-3:
        raise StageError(
            f"scene {scene}: model {model_dir} image {image.name!r}: keypoint {first} is at {model_xy.tolist()} "
            f"in the model but not in database {database}; the model was not made from this database"
        )


def read_points(rec, image_index: dict[int, int]):
    """Points sorted by id, and their tracks: (point ids, xyz, color, error,
    observations per point, image row and point2D index of every observation),
    the observations of each point sorted by (image row, point2D index)."""
    points = sorted(rec.points3D.items())
    xyz = np.empty((len(points), 3))
    color = np.empty((len(points), 3), dtype=np.uint8)
    error = np.empty(len(points))
    point_row, image_row, point2d = [], [], []
    for row, (_, point) in enumerate(points):
        xyz[row], color[row], error[row] = point.xyz, point.color, point.error
        for element in point.track.elements:
            point_row.append(row)
            image_row.append(image_index[element.image_id])
            point2d.append(element.point2D_idx)
    point_row = np.array(point_row, dtype=np.int64)
    image_row = np.array(image_row, dtype=np.int32)
    point2d = np.array(point2d, dtype=np.int32)
    order = np.lexsort((point2d, image_row, point_row))
    counts = np.bincount(point_row, minlength=len(points))
    point_ids = np.array([pid for pid, _ in points], dtype=np.int64)
    return point_ids, xyz, color, error, counts, image_row[order], point2d[order]


def export_scene(scene: str, model_dir: Path, database: Path, output: Path) -> dict[str, int]:
    import pycolmap

    logger = get_logger()
    rec = read_model(scene, model_dir)
    images = sorted((img for img in rec.images.values() if img.has_pose), key=lambda img: img.image_id)
    if not images:
        raise StageError(f"scene {scene}: model {model_dir} has no registered image")
    if not database.is_file():
        raise StageError(f"scene {scene}: COLMAP database {database} does not exist")
    image_index = {img.image_id: row for row, img in enumerate(images)}
    camera_ids = sorted({img.camera_id for img in images})
    camera_index = {cid: row for row, cid in enumerate(camera_ids)}

    point_ids, xyz, color, error, counts, obs_image, obs_point2d = read_points(rec, image_index)
    if not len(point_ids):
        raise StageError(f"scene {scene}: model {model_dir} has no 3D points")
    logger.info("read %d points with %d observations", len(point_ids), len(obs_image))

    # Keypoints and descriptors image by image: only one image's descriptors
    # are held besides the output (the database's descriptors of all images
    # are several times the observed ones).
    obs_xy = np.empty((len(obs_image), 2), dtype=np.float32)
    obs_desc = np.empty((len(obs_image), 128), dtype=np.uint8)
    # Rows moved as one 128-byte item each (a void dtype view): numpy copies
    # a fancy-indexed row of a [n, 128] uint8 array element by element, and a
    # void item with one copy.
    desc_rows = obs_desc.view(DESCRIPTOR_ROW).reshape(-1)
    by_image = np.argsort(obs_image, kind="stable")
    bounds = np.searchsorted(obs_image[by_image], np.arange(len(images) + 1))
    with pycolmap.Database.open(database) as db:
        for img_row, image in enumerate(images):
            rows = by_image[bounds[img_row] : bounds[img_row + 1]]
            indices = obs_point2d[rows]
            keypoints, descriptors = image_features(scene, db, database, image.image_id)
            if len(rows):
                check_keypoints(scene, model_dir, database, image, indices, keypoints, len(descriptors))
                obs_xy[rows] = keypoints[indices, :2]
                desc_rows[rows] = np.ascontiguousarray(descriptors).view(DESCRIPTOR_ROW).reshape(-1)[indices]
            if (img_row + 1) % 200 == 0:
                logger.info("read keypoints and descriptors of %d/%d images", img_row + 1, len(images))

    params, num_params = padded_params([rec.cameras[cid].params for cid in camera_ids])
    with atomic_output(output) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format_version"] = SCENE_FORMAT_VERSION
            f.attrs["scene"] = scene
            f.attrs["num_images"] = len(images)
            f.attrs["num_points"] = len(point_ids)
            f.attrs["num_observations"] = len(obs_image)
            cams = f.create_group("cameras")
            write_strings(cams, "model", [rec.cameras[cid].model.name for cid in camera_ids])
            cams["width"] = np.array([rec.cameras[cid].width for cid in camera_ids], dtype=np.int32)
            cams["height"] = np.array([rec.cameras[cid].height for cid in camera_ids], dtype=np.int32)
            cams["params"] = params
            cams["num_params"] = num_params
            imgs = f.create_group("images")
            write_strings(imgs, "name", [img.name for img in images])
            imgs["camera_index"] = np.array([camera_index[img.camera_id] for img in images], dtype=np.int32)
            poses = [img.cam_from_world() for img in images]
            # Rigid3d stores the quaternion as (x, y, z, w); the layout is (w, x, y, z).
            imgs["qvec"] = np.array([np.roll(p.rotation.quat, 1) for p in poses], dtype=np.float64)
            imgs["tvec"] = np.array([p.translation for p in poses], dtype=np.float64)
            imgs["image_id"] = np.array([img.image_id for img in images], dtype=np.int64)
            pts = f.create_group("points")
            pts["xyz"] = xyz
            pts["color"] = color
            pts["error"] = error
            pts["point3D_id"] = point_ids
            tracks = f.create_group("tracks")
            tracks["offsets"] = csr_offsets(counts)
            tracks["image_index"] = obs_image
            tracks["point2D_index"] = obs_point2d
            tracks["keypoint"] = obs_xy
            tracks["descriptor"] = obs_desc
    stats = {"images": len(images), "points": len(point_ids), "observations": len(obs_image)}
    logger.info("scene %s: exported %d images, %d points, %d observations to %s", scene, *stats.values(), output)
    return stats


def main(scene: str, model_dir: Path, database: Path, output: Path) -> dict[str, int]:
    start = time.time()
    stats = export_scene(scene, model_dir, database, output)
    get_logger().info("export took %.1f s", time.time() - start)
    return stats


if "snakemake" in globals():
    setup_logging(snakemake.log[0])  # noqa: F821
    run_stage(
        main,
        snakemake.wildcards.scene,  # noqa: F821
        Path(snakemake.input.model),  # noqa: F821
        Path(snakemake.input.database),  # noqa: F821
        Path(snakemake.output.scene),  # noqa: F821
    )
elif __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("model", type=Path, help="COLMAP model folder")
    parser.add_argument("database", type=Path, help="COLMAP database")
    parser.add_argument("output", type=Path, help="scene.h5 to write")
    parser.add_argument("--scene", default="scene", help="scene name used in messages")
    args = parser.parse_args()
    setup_logging()
    run_stage(main, args.scene, args.model, args.database, args.output)
