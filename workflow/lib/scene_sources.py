"""Where a scene's data comes from, from its entry under `scenes:` of the
config: the one place that says which photos, queries and ground truth a scene
has. Used by the workflow (workflow/rules/common.smk) and by the nightly
rebuild (ops/nightly_rebuild.py), which reads the config without Snakemake.

A synthetic scene's paths point at what render_synthetic writes; other scenes
give theirs in the config (relative to the working directory).
"""

from pathlib import Path
from typing import Any

from config_defaults import definition_defaults

IMAGE_EXTENSIONS = {".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp", ".pgm", ".ppm"}
SOURCE_KEYS = ("images", "queries", "intrinsics", "reference_poses", "ground_truth")


def synthetic_root(scene: str) -> str:
    """Folder render_synthetic writes a synthetic scene's photos and ground truth to."""
    return f"results/{scene}/data"


def has_queries(spec: dict[str, Any]) -> bool:
    """Whether the scene has query photos to localize (poses.txt is a target)."""
    if "synthetic" in spec:
        # The schema's defaults too: the nightly reads an unvalidated config.
        return {**definition_defaults("synthetic"), **spec["synthetic"]}["num_queries"] > 0
    return spec.get("queries") is not None


def has_ground_truth(spec: dict[str, Any]) -> bool:
    """Whether the evaluation scores this scene (eval.json is a target)."""
    return has_queries(spec) and ("synthetic" in spec or spec.get("ground_truth") is not None)


def scene_sources(scene: str, spec: dict[str, Any]) -> dict[str, str | None]:
    """Resolved data paths of a scene (str, or None when it has none)."""
    if "synthetic" in spec:
        root = synthetic_root(scene)
        sources = {
            "images": f"{root}/images",
            "queries": f"{root}/queries" if has_queries(spec) else None,
            "intrinsics": f"{root}/gt/intrinsics.txt",
            "reference_poses": f"{root}/gt/poses.txt",
            "ground_truth": f"{root}/gt/poses.txt",
        }
    else:
        sources = {key: spec.get(key) for key in SOURCE_KEYS}
    sources["colmap_model"] = spec.get("colmap_model")
    sources["database"] = spec.get("database")
    return sources


def list_images(folder: Path) -> list[str]:
    """Image files below `folder` as sorted names relative to it."""
    return sorted(
        str(path.relative_to(folder))
        for path in folder.rglob("*")
        if path.is_file() and path.suffix.lower() in IMAGE_EXTENSIONS and not path.name.startswith(".")
    )
