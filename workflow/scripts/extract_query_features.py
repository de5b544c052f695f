"""SIFT features of the query photos, with the mapping settings, to queries.h5
(schemas/queries_h5.md).

Queries are either a folder of photos or a list of names inside the scene's
image folder (held out of the map). A query camera is `known` when the
scene's intrinsics list it, `exif` when COLMAP read a focal length from the
photo's EXIF data, and `guessed` otherwise (COLMAP's 1.2 x max side prior).
An unreadable query image is kept with no features and a warning, so that
the localizer reports it instead of silently dropping it.
"""

import argparse
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from h5layout import QUERIES_FORMAT_VERSION, csr_offsets, padded_params, write_strings
from run_sfm import (
    SfmOptions,
    check_image_folder,
    check_query_overlap,
    checked_names,
    extraction_options,
    held_out_names,
    list_images,
    readable_images,
)
from stage_io import StageError, atomic_output, get_logger, run_stage, setup_logging
from text_formats import Camera, FormatError, read_intrinsics


def query_images(scene: str, queries: Path, images: Path | None) -> tuple[Path, list[str]]:
    """The folder the query names are relative to, and the names."""
    if queries.is_dir():
        names = list_images(queries)
        if not names:
            raise StageError(f"scene {scene}: query folder {queries} contains no images")
        names = checked_names(scene, queries, names)
        if images is not None and images.is_dir():
            check_query_overlap(scene, images, list_images(images), queries, names)
        return queries, names
    all_names = check_image_folder(scene, images)
    names = held_out_names(scene, queries, all_names)
    if not names:
        raise StageError(f"scene {scene}: query list {queries} is empty")
    return images, names


def keypoint_scale_orientation(keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """COLMAP's affine keypoint (x, y, a11, a12, a21, a22) -> scale, orientation."""
    a11, a12, a21, a22 = keypoints[:, 2], keypoints[:, 3], keypoints[:, 4], keypoints[:, 5]
    scale = 0.5 * (np.hypot(a11, a21) + np.hypot(a12, a22))
    return scale.astype(np.float32), np.arctan2(a21, a11).astype(np.float32)


def extract_query_features(
    scene: str,
    queries: Path,
    output: Path,
    options: SfmOptions,
    images: Path | None = None,
    intrinsics: Path | None = None,
    num_threads: int = -1,
) -> dict[str, int]:
    import pycolmap

    logger = get_logger()
    folder, names = query_images(scene, queries, images)
    try:
        known = read_intrinsics(intrinsics) if intrinsics else {}
    except FormatError as err:
        raise StageError(f"scene {scene}: {err}") from err
    readable = readable_images(scene, folder, names)
    logger.info("scene %s: extracting SIFT from %d query images in %s", scene, len(readable), folder)

    per_query = {}
    with tempfile.TemporaryDirectory(prefix="queries-") as tmp:
        database = Path(tmp) / "queries.db"
        if readable:
            pycolmap.extract_features(
                database,
                folder,
                image_names=readable,
                camera_mode=pycolmap.CameraMode.PER_IMAGE,
                extraction_options=extraction_options(options, num_threads),
                device=pycolmap.Device.cpu,
            )
            with pycolmap.Database.open(database) as db:
                for image in db.read_all_images():
                    camera = db.read_camera(image.camera_id)
                    keypoints = db.read_keypoints(image.image_id).reshape(-1, 6)
                    descriptors = np.asarray(db.read_descriptors(image.image_id).data).reshape(-1, 128)
                    per_query[image.name] = (camera, keypoints, descriptors)

    rows = []
    for name in names:
        if name not in per_query:
            logger.warning("scene %s: query %s could not be read; stored with no features", scene, folder / name)
            rows.append((name, known.get(name), None, np.zeros((0, 6), np.float32), np.zeros((0, 128), np.uint8)))
            continue
        camera, keypoints, descriptors = per_query[name]
        rows.append((name, known.get(name), camera, keypoints, descriptors))

    cameras, sources = [], []
    for name, known_camera, camera, _, _ in rows:
        if known_camera is not None:
            if camera is not None and (camera.width, camera.height) != (known_camera.width, known_camera.height):
                raise StageError(
                    f"scene {scene}: {intrinsics} gives query {name} a size of {known_camera.width}x"
                    f"{known_camera.height}, but the image is {camera.width}x{camera.height}"
                )
            cameras.append(known_camera)
            sources.append("known")
        elif camera is not None:
            cameras.append(Camera(camera.model.name, camera.width, camera.height, tuple(camera.params)))
            sources.append("exif" if camera.has_prior_focal_length else "guessed")
        else:
            cameras.append(Camera("SIMPLE_PINHOLE", 0, 0, (np.nan, np.nan, np.nan)))
            sources.append("unreadable")

    counts = [len(row[3]) for row in rows]
    all_keypoints = np.concatenate([row[3] for row in rows]) if rows else np.zeros((0, 6), np.float32)
    scale, orientation = keypoint_scale_orientation(all_keypoints)
    params, num_params = padded_params([cam.params for cam in cameras])
    with atomic_output(output) as tmp_out:
        with h5py.File(tmp_out, "w") as f:
            f.attrs["format_version"] = QUERIES_FORMAT_VERSION
            f.attrs["scene"] = scene
            f.attrs["num_queries"] = len(rows)
            f.attrs["num_features"] = int(sum(counts))
            q = f.create_group("queries")
            write_strings(q, "name", [row[0] for row in rows])
            q["width"] = np.array([cam.width for cam in cameras], dtype=np.int32)
            q["height"] = np.array([cam.height for cam in cameras], dtype=np.int32)
            write_strings(q, "camera_model", [cam.model for cam in cameras])
            q["camera_params"] = params
            q["camera_num_params"] = num_params
            write_strings(q, "camera_source", sources)
            feats = f.create_group("features")
            feats["offsets"] = csr_offsets(counts)
            feats["keypoint"] = all_keypoints[:, :2].astype(np.float32)
            feats["scale"] = scale
            feats["orientation"] = orientation
            feats["descriptor"] = np.concatenate([row[4] for row in rows]).astype(np.uint8).reshape(-1, 128)
    stats = {"queries": len(rows), "features": int(sum(counts))}
    logger.info(
        "scene %s: %d queries, %d features (%s) -> %s",
        scene,
        len(rows),
        sum(counts),
        ", ".join(f"{s}: {sources.count(s)}" for s in sorted(set(sources))),
        output,
    )
    return stats


def main(
    scene: str,
    queries: Path,
    output: Path,
    options: SfmOptions,
    images: Path | None = None,
    intrinsics: Path | None = None,
    num_threads: int = -1,
) -> dict[str, int]:
    start = time.time()
    stats = extract_query_features(scene, queries, output, options, images, intrinsics, num_threads)
    get_logger().info("query features took %.1f s", time.time() - start)
    return stats


if "snakemake" in globals():
    setup_logging(snakemake.log[0], capture_native=True)  # noqa: F821
    _sources = snakemake.params.sources  # noqa: F821
    run_stage(
        main,
        scene=snakemake.wildcards.scene,  # noqa: F821
        queries=Path(_sources["queries"]),
        output=Path(snakemake.output.queries),  # noqa: F821
        options=SfmOptions.from_config(snakemake.params.options),  # noqa: F821
        images=Path(_sources["images"]) if _sources.get("images") else None,
        intrinsics=Path(_sources["intrinsics"]) if _sources.get("intrinsics") else None,
        num_threads=snakemake.threads,  # noqa: F821
    )
elif __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("queries", type=Path, help="folder of query photos, or a list of names inside --images")
    parser.add_argument("output", type=Path, help="queries.h5 to write")
    parser.add_argument("--images", type=Path, help="mapping image folder (for a query list)")
    parser.add_argument("--intrinsics", type=Path, help="known cameras: name MODEL width height params...")
    parser.add_argument("--scene", default="scene")
    parser.add_argument("--threads", type=int, default=-1)
    args = parser.parse_args()
    setup_logging()
    run_stage(
        main,
        args.scene,
        args.queries,
        args.output,
        SfmOptions.from_config({}),
        args.images,
        args.intrinsics,
        args.threads,
    )
