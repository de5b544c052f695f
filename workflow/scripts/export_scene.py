"""Export a COLMAP model and its database to scene.h5 (schemas/scene_h5.md).

Only registered images are exported. Each observation carries its keypoint
position (from the model) and its SIFT descriptor (from the database).
"""

import argparse
import time
from pathlib import Path

import h5py
import numpy as np

from h5layout import SCENE_FORMAT_VERSION, padded_params, write_strings, csr_offsets
from stage_io import StageError, atomic_output, get_logger, run_stage, setup_logging


def read_model(scene: str, model_dir: Path):
    import pycolmap

    if not model_dir.is_dir():
        raise StageError(f"scene {scene}: COLMAP model folder {model_dir} does not exist")
    try:
        return pycolmap.Reconstruction(model_dir)
    except Exception as err:  # pycolmap raises ValueError/RuntimeError for bad models
        raise StageError(f"scene {scene}: cannot read COLMAP model {model_dir}: {err}") from err


def read_descriptors(scene: str, database: Path, image_ids: list[int]) -> dict[int, np.ndarray]:
    import pycolmap

    if not database.is_file():
        raise StageError(f"scene {scene}: COLMAP database {database} does not exist")
    descriptors = {}
    with pycolmap.Database.open(database) as db:
        for image_id in image_ids:
            if not db.exists_descriptors(image_id):
                raise StageError(f"scene {scene}: database {database} has no descriptors for image id {image_id}")
            data = np.asarray(db.read_descriptors(image_id).data)
            if data.ndim != 2 or data.shape[1] != 128 or data.dtype != np.uint8:
                raise StageError(
                    f"scene {scene}: database {database}: descriptors of image id {image_id} are "
                    f"{data.dtype} {data.shape}, expected uint8 [n, 128] SIFT"
                )
            descriptors[image_id] = data
    return descriptors


def export_scene(scene: str, model_dir: Path, database: Path, output: Path) -> dict[str, int]:
    logger = get_logger()
    rec = read_model(scene, model_dir)
    images = sorted((img for img in rec.images.values() if img.has_pose), key=lambda img: img.image_id)
    if not images:
        raise StageError(f"scene {scene}: model {model_dir} has no registered image")
    image_index = {img.image_id: row for row, img in enumerate(images)}
    camera_ids = sorted({img.camera_id for img in images})
    camera_index = {cid: row for row, cid in enumerate(camera_ids)}
    descriptors = read_descriptors(scene, database, [img.image_id for img in images])

    point_ids = sorted(rec.point3D_ids())
    if not point_ids:
        raise StageError(f"scene {scene}: model {model_dir} has no 3D points")
    xyz = np.empty((len(point_ids), 3))
    color = np.empty((len(point_ids), 3), dtype=np.uint8)
    error = np.empty(len(point_ids))
    counts = np.empty(len(point_ids), dtype=np.int64)
    obs_image, obs_point2d, obs_xy, obs_desc = [], [], [], []
    for row, pid in enumerate(point_ids):
        point = rec.points3D[pid]
        xyz[row], color[row], error[row] = point.xyz, point.color, point.error
        elements = sorted((image_index[el.image_id], el.point2D_idx) for el in point.track.elements)
        counts[row] = len(elements)
        for img_row, p2d in elements:
            image = images[img_row]
            obs_image.append(img_row)
            obs_point2d.append(p2d)
            obs_xy.append(image.points2D[p2d].xy)
            obs_desc.append(descriptors[image.image_id][p2d])
        if (row + 1) % 50000 == 0:
            logger.info("exported %d/%d points", row + 1, len(point_ids))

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
            pts["point3D_id"] = np.array(point_ids, dtype=np.int64)
            tracks = f.create_group("tracks")
            tracks["offsets"] = csr_offsets(counts)
            tracks["image_index"] = np.array(obs_image, dtype=np.int32)
            tracks["point2D_index"] = np.array(obs_point2d, dtype=np.int32)
            tracks["keypoint"] = np.array(obs_xy, dtype=np.float32).reshape(-1, 2)
            tracks["descriptor"] = np.array(obs_desc, dtype=np.uint8).reshape(-1, 128)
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
