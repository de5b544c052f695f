"""Top-down picture of a compressed map (Fig. 1 of Camposeco et al.): every
scene point faint grey, the map's full points red, its compressed points
green, and the database cameras (centre and viewing direction).

"Top-down" is along the mean camera up direction (minus the camera y axis in
world coordinates), so it needs no gravity; the horizontal axis is the main
direction of the camera centres. The view is cropped to the 1-99th
percentiles of the scene points so that a few far SfM outliers do not shrink
the picture. A map whose compression failed (0-byte placeholder, compress.json
`failed`) is drawn as the scene alone with the reason in the title.
"""

import argparse
import json
from pathlib import Path

import h5py
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from h5layout import read_map_positions  # noqa: E402
from stage_io import atomic_output, get_logger, run_stage, setup_logging  # noqa: E402
from text_formats import quaternion_to_rotation  # noqa: E402
from top_down import top_down_basis  # noqa: E402


def read_cameras(f: h5py.File) -> tuple[list[np.ndarray], np.ndarray]:
    qvec, tvec = f["images/qvec"][()], f["images/tvec"][()]
    rotations = [quaternion_to_rotation(q) for q in qvec]
    centres = np.array([-R.T @ t for R, t in zip(rotations, tvec)]).reshape(-1, 3)
    return rotations, centres


def read_map_points(map_path: Path, status_path: Path | None) -> tuple[np.ndarray, np.ndarray, dict, str]:
    """Full and compressed positions and root attributes, or a failure reason."""
    if status_path is not None:
        status = json.loads(Path(status_path).read_text())
        if status.get("status") != "ok":
            return np.empty((0, 3)), np.empty((0, 3)), {}, f"{status.get('stage')} failed: {status.get('reason')}"
    if Path(map_path).stat().st_size == 0:
        return np.empty((0, 3)), np.empty((0, 3)), {}, "no map (0-byte placeholder)"
    with h5py.File(map_path, "r") as f:
        attrs = {k: f.attrs[k] for k in f.attrs}
        return read_map_positions(f, "full/xyz"), read_map_positions(f, "compressed/xyz"), attrs, ""


def plot_map(scene_path: Path, map_path: Path, picture: Path, status_path: Path | None = None, title: str = "") -> dict:
    with h5py.File(scene_path, "r") as f:
        points = f["points/xyz"][()]
        rotations, centres = read_cameras(f)
    full, compressed, attrs, failure = read_map_points(map_path, status_path)
    basis = top_down_basis(rotations, centres)
    project = lambda xyz: np.asarray(xyz, dtype=float).reshape(-1, 3) @ basis  # noqa: E731
    fig, ax = plt.subplots(figsize=(7, 6))
    scene_2d = project(points)
    ax.scatter(scene_2d[:, 0], scene_2d[:, 1], s=1.5, c="0.6", alpha=0.5, linewidths=0, label=f"scene ({len(points)})")
    if len(compressed):
        c2 = project(compressed)
        ax.scatter(c2[:, 0], c2[:, 1], s=3, c="tab:green", linewidths=0, label=f"compressed ({len(compressed)})")
    if len(full):
        f2 = project(full)
        ax.scatter(f2[:, 0], f2[:, 1], s=6, c="tab:red", linewidths=0, label=f"full ({len(full)})")
    cam_2d = project(centres)
    span = np.ptp(scene_2d, axis=0).max() if len(scene_2d) else 1.0
    ax.scatter(cam_2d[:, 0], cam_2d[:, 1], s=25, marker="^", c="k", label=f"cameras ({len(centres)})")
    for R, c in zip(rotations, cam_2d):
        direction = project(R[2])[0]  # camera z axis = viewing direction
        norm = np.linalg.norm(direction)
        if norm > 1e-9:
            d = direction / norm * 0.05 * span
            ax.plot([c[0], c[0] + d[0]], [c[1], c[1] + d[1]], "k-", linewidth=0.8)
    if len(scene_2d) > 10:
        lo = np.minimum(np.percentile(scene_2d, 1, axis=0), cam_2d.min(axis=0))
        hi = np.maximum(np.percentile(scene_2d, 99, axis=0), cam_2d.max(axis=0))
        pad = 0.05 * (hi - lo)
        ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
        ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
    ax.set_aspect("equal", adjustable="datalim")
    if attrs:
        subtitle = (
            f"{attrs['method']} @ budget {float(attrs['budget']):g}: "
            f"{int(attrs['bytes_used']) / 1e6:.3f} MB of {int(attrs['uncompressed_bytes']) / 1e6:.3f} MB"
        )
    else:
        subtitle = failure
    ax.set_title(f"{title or scene_path.parent.name}\n{subtitle}", fontsize=9)
    ax.legend(fontsize=7, loc="best", markerscale=2)
    with atomic_output(picture) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    stats = {"scene_points": len(points), "full": len(full), "compressed": len(compressed), "cameras": len(centres)}
    get_logger().info("%s: %s", picture, stats)
    return stats


if "snakemake" in globals():
    setup_logging(snakemake.log[0])  # noqa: F821
    run_stage(
        plot_map,
        Path(snakemake.input.scene),  # noqa: F821
        Path(snakemake.input.map),  # noqa: F821
        Path(snakemake.output.picture),  # noqa: F821
        Path(snakemake.input.status),  # noqa: F821
        snakemake.wildcards.scene,  # noqa: F821
    )
elif __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scene", type=Path, help="scene.h5")
    parser.add_argument("map", type=Path, help="map.h5")
    parser.add_argument("picture", type=Path, help="PNG to write")
    parser.add_argument("--status", type=Path, help="compress.json of a sweep variant")
    parser.add_argument("--title", default="")
    args = parser.parse_args()
    setup_logging()
    run_stage(plot_map, args.scene, args.map, args.picture, args.status, args.title)
