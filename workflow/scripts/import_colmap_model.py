"""Plug in an existing COLMAP reconstruction instead of running SfM.

Reads the model (binary or text), Sim3-aligns it to `reference_poses` when
given, and writes it as a binary model next to a copy of its database, at the
same paths the `sfm` rule writes, so every later stage is the same.
"""

import argparse
import shutil
from pathlib import Path

from export_scene import read_model
from run_sfm import align_to_reference, check_reference_poses
from stage_io import StageError, atomic_output, get_logger, run_stage, setup_logging
from text_formats import FormatError, read_poses


def main(
    scene: str,
    colmap_model: Path,
    database: Path,
    model_out: Path,
    database_out: Path,
    reference_poses: Path | None = None,
) -> None:
    logger = get_logger()
    if not database.is_file():
        raise StageError(f"scene {scene}: COLMAP database {database} does not exist")
    rec = read_model(scene, colmap_model)
    if rec.num_reg_images() == 0:
        raise StageError(f"scene {scene}: COLMAP model {colmap_model} has no registered image")
    logger.info(
        "scene %s: imported %d images, %d points from %s", scene, rec.num_reg_images(), rec.num_points3D(), colmap_model
    )
    if reference_poses:
        try:
            reference = read_poses(reference_poses)
        except FormatError as err:
            raise StageError(f"scene {scene}: {err}") from err
        check_reference_poses(
            scene, reference_poses, reference, [img.name for img in rec.images.values() if img.has_pose]
        )
        align_to_reference(scene, rec, reference, reference_poses)
    with atomic_output(database_out) as tmp_db:
        shutil.copyfile(database, tmp_db)
    with atomic_output(model_out, is_dir=True) as tmp_model:
        rec.write(tmp_model)


if "snakemake" in globals():
    setup_logging(snakemake.log[0], capture_native=True)  # noqa: F821
    _sources = snakemake.params.sources  # noqa: F821
    run_stage(
        main,
        snakemake.wildcards.scene,  # noqa: F821
        Path(_sources["colmap_model"]),
        Path(_sources["database"]),
        Path(snakemake.output.model),  # noqa: F821
        Path(snakemake.output.database),  # noqa: F821
        Path(_sources["reference_poses"]) if _sources.get("reference_poses") else None,
    )
elif __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("colmap_model", type=Path)
    parser.add_argument("database", type=Path)
    parser.add_argument("output", type=Path, help="folder: writes model/ and database.db")
    parser.add_argument("--reference-poses", type=Path)
    parser.add_argument("--scene", default="scene")
    args = parser.parse_args()
    setup_logging()
    run_stage(
        main,
        args.scene,
        args.colmap_model,
        args.database,
        args.output / "model",
        args.output / "database.db",
        args.reference_poses,
    )
