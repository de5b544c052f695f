"""Render a synthetic scene: photo-like images with exact ground truth.

Two presets. `courtyard` (the embedded default) is a handful of finite
textured rectangles (ground, back facade, side facades, a ramp, a
free-standing panel) seen from an arc of cameras. `street` is a street wall
of many facades along a slowly winding centre line (street_layout), each with
its own texture, side walls where neighbouring setbacks differ and a ground
strip, seen by mapping cameras walking along the line at eye height and by
held-out query cameras between them; its size is num_mapping and num_facades.

Every pixel is rendered by numpy ray casting (nearest hit), supersampling
(2x2 by default) and trilinear mip-mapped texture lookup, so distant and
grazing texture does not alias, under a smooth sky. Each plane is tested only
against the rays of the pixels inside its image bounding box
(visible_planes), so a photo costs about its pixel count times the few planes
it sees, whatever the size of the scene; street textures are built when a
photo first sees them and dropped beyond kTextureCacheBytes. Textures are
procedural, deterministic from the seed (one stream per plane) and never
periodic: several octaves of value noise plus thousands of random discs and
rectangles, which gives SIFT thousands of distinctive, repeatable features.

Coordinates: world x right, y forward (into the scene), z up. Cameras follow
COLMAP: x right, y down, z forward; poses are cam_from_world; pixel column j
has u = j + 0.5 at its centre (top-left pixel centre is (0.5, 0.5)).

Output layout of `render_scene(options, out_dir)`:
    out_dir/images/map_000.jpg ...      mapping photos
    out_dir/queries/query_000.jpg ...   query photos
    out_dir/gt/poses.txt                all images, `name qw qx qy qz tx ty tz`
    out_dir/gt/intrinsics.txt           all images, PINHOLE f f cx cy
    out_dir/gt/scene.json               extent, planes, camera layout

Atomicity: every file is written to a temporary file in its own folder and then
renamed with os.replace, so no reader ever sees a partial file. The images are
written first and the ground-truth files last (scene.json very last), so a
complete gt/ folder implies complete image folders. Stale map_*/query_* images
of an earlier, larger render in the same folder are removed.

Entry points: `main(options, out_dir)`; Snakemake `script:` (options from
`snakemake.params.options`, output folder `snakemake.output.root` or the
parent of `snakemake.output.images`, log `snakemake.log[0]`); and a CLI, see
`--help`.
"""

import argparse
import dataclasses
import json
import logging
import multiprocessing
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from stage_io import atomic_output
from text_formats import (
    Camera,
    Pose,
    atomic_write_text,
    rotation_to_quaternion,
    write_intrinsics,
    write_poses,
)

LOGGER = logging.getLogger("render_synthetic")

# Sub-pixel samples per axis (kSupersampling^2 rays per pixel).
kSupersampling = 2
# Rays cast per chunk; bounds the memory of the vectorised renderer.
kChunkRays = 1 << 18
# Version of gt/scene.json.
kSceneFormatVersion = 1
# Point all cameras look at (roughly the centre of the visible structure).
kLookAt = np.array([0.0, 1.5, 1.3])
# Mapping arc: radius around the look-at point (horizontal) and angular span.
kArcRadius = 9.0
kArcHalfSpanDeg = 30.0
kCameraHeight = 2.4
# Texture content in world units: largest noise cell, disc/rectangle radius
# range, shapes per square unit, grain cell.
kNoiseLargest = 2.5
kShapeRadii = (0.012, 0.35)
kShapesPerUnitArea = 30.0
kGrainSize = 0.02
# Cameras closer than this (camera z) to a plane point do not see it: the
# near plane of the per-image culling.
kNearZ = 1e-6
# Bytes of texture pyramids kept in memory; textures of planes not seen by the
# current photo are dropped, least recently used first, beyond this.
kTextureCacheBytes = 1 << 30

# Street preset, in metres. The centre line of the street winds slowly (its
# heading is a sum of two seeded sinusoids); the facades stand on its left,
# each a vertical rectangle set back from the line by its own distance, joined
# to the next one by a side wall where the setbacks differ, each with its own
# ground strip. The cameras walk along the centre line at eye height, facing
# the facades with a slow yaw sweep, so every facade is seen at moderate
# angles by about kCamerasPerFacade consecutive photos.
kPresets = ("courtyard", "street")
kCamerasPerFacade = 8
kFacadeWidth = (6.0, 14.0)
kFacadeHeight = (6.0, 16.0)
kFacadeSetback = (8.0, 10.5)
kHeadingAmplitudeDeg = (6.0, 12.0)
kHeadingWavelength = (120.0, 400.0)
kPathStep = 0.05
kStreetCameraHeight = 1.7
kStreetYawDeg = 20.0
kStreetYawPeriod = 16
kStreetPitchDeg = 8.0
# About half the width of facade a photo sees.
kStreetMargin = 5.0
# Ground strips reach this far behind the centre line and past each end of
# their facade (no gaps at bends); neighbours differ in height by
# kGroundStep so that the overlap always shows the same strip.
kGroundBehind = 1.5
kGroundOverlap = 1.0
kGroundStep = 0.002
kMinSideWall = 0.2


@dataclass(frozen=True)
class SyntheticOptions:
    """Options of the synthetic scene; defaults mirror schemas/config.schema.yaml."""

    # Number of mapping cameras (on an arc in front of the facades).
    num_mapping: int = 12
    # Number of query cameras (between mapping cameras, randomly perturbed).
    num_queries: int = 4
    # Image size in pixels.
    width: int = 640
    height: int = 480
    # Textured planes, in order: ground, back facade, left facade, right
    # facade, ramp, free-standing panel.
    num_planes: int = 3
    # Focal length in pixels as a fraction of the image width.
    focal_factor: float = 0.9
    # Texture resolution along the longer side of each plane, in texels.
    texture_size: int = 2048
    # Seed of textures, camera jitter and exposure.
    seed: int = 0
    # JPEG quality of the written photos.
    jpeg_quality: int = 95
    # Scene layout: "courtyard" (the planes above, cameras on an arc) or
    # "street" (a winding street wall of facades, cameras along the street).
    preset: str = "courtyard"
    # Street only: facades along the street; 0 = one per kCamerasPerFacade
    # mapping cameras (at least 2), which keeps consecutive photos overlapping.
    num_facades: int = 0
    # Sub-pixel samples per axis (supersampling^2 rays per pixel).
    supersampling: int = kSupersampling

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Raise ValueError naming the first invalid field."""
        integer_bounds = {
            "num_mapping": (3, None),
            "num_queries": (0, None),
            "width": (64, None),
            "height": (48, None),
            "num_planes": (1, 6),
            "texture_size": (256, None),
            "seed": (None, None),
            "jpeg_quality": (50, 100),
            "num_facades": (0, None),
            "supersampling": (1, 4),
        }
        for name, (low, high) in integer_bounds.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"SyntheticOptions.{name} must be an integer, got {value!r}")
            if low is not None and value < low:
                raise ValueError(f"SyntheticOptions.{name} must be >= {low}, got {value}")
            if high is not None and value > high:
                raise ValueError(f"SyntheticOptions.{name} must be <= {high}, got {value}")
        if self.preset not in kPresets:
            raise ValueError(f"SyntheticOptions.preset must be one of {', '.join(kPresets)}, got {self.preset!r}")
        if self.preset != "street" and self.num_facades != 0:
            raise ValueError("SyntheticOptions.num_facades applies to preset street only")
        focal = self.focal_factor
        if isinstance(focal, bool) or not isinstance(focal, (int, float)) or not np.isfinite(focal) or focal <= 0:
            raise ValueError(f"SyntheticOptions.focal_factor must be a finite number > 0, got {focal!r}")

    @property
    def focal(self) -> float:
        return float(self.focal_factor) * self.width

    @property
    def street_facades(self) -> int:
        """Facades of the street preset (num_facades, or the automatic count)."""
        return self.num_facades or max(2, -(-self.num_mapping // kCamerasPerFacade))


@dataclass(frozen=True)
class Plane:
    """Finite rectangle {origin + a*axis_u + b*axis_v : 0<=a<=size_u, 0<=b<=size_v}.

    axis_u and axis_v are orthonormal; normal = axis_u x axis_v. Texture texel
    (row r, column c) covers a in [c, c+1) * size_u / texture columns and b in
    [r, r+1) * size_v / texture rows.
    """

    name: str
    origin: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    size_u: float
    size_v: float
    # Linear RGB tint multiplied with the grey texture.
    tint: tuple[float, float, float]

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.axis_u, self.axis_v)

    def corners(self) -> np.ndarray:
        o, u, v = self.origin, self.axis_u * self.size_u, self.axis_v * self.size_v
        return np.stack([o, o + u, o + u + v, o + v])


@dataclass(frozen=True)
class CameraPose:
    name: str
    # cam_from_world rotation and translation.
    rotation: np.ndarray
    translation: np.ndarray
    # Multiplicative exposure of this photo.
    exposure: float

    @property
    def center(self) -> np.ndarray:
        return -self.rotation.T @ self.translation


def _rng(seed: int, *stream: int) -> np.random.Generator:
    """Independent generator per purpose (1: texture of plane i, 2: cameras),
    so e.g. adding planes does not move the cameras. Negative seeds are valid."""
    words = [int(seed), *stream] if seed >= 0 else [-int(seed), *stream, 1]
    return np.random.default_rng(words)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _vertical_plane(name, start_xy, end_xy, z0, height, tint) -> Plane:
    """Vertical rectangle from start to end (horizontal), z in [z0, z0 + height]."""
    start = np.array([start_xy[0], start_xy[1], z0], dtype=np.float64)
    delta = np.array([end_xy[0] - start_xy[0], end_xy[1] - start_xy[1], 0.0])
    return Plane(
        name, start, _unit(delta), np.array([0.0, 0.0, 1.0]), float(np.linalg.norm(delta)), float(height), tint
    )


def scene_planes(num_planes: int) -> list[Plane]:
    """The first num_planes planes of the fixed scene layout."""
    side = np.array([-np.sin(np.radians(30.0)), -np.cos(np.radians(30.0))])  # left facade direction
    left_end = np.array([-5.0, 4.0]) + 5.0 * side
    right_end = np.array([5.0, 4.0]) + 5.0 * side * np.array([-1.0, 1.0])
    ramp_u = np.array([np.cos(np.radians(-20.0)), np.sin(np.radians(-20.0)), 0.0])
    ramp_v = _unit(
        np.cross(np.array([0.0, 0.0, 1.0]), ramp_u) * np.cos(np.radians(25.0))
        + np.array([0.0, 0.0, np.sin(np.radians(25.0))])
    )
    panel_start, panel_end = np.array([-2.6, 0.2]), np.array([-0.9, 1.2])
    planes = [
        Plane(
            "ground",
            np.array([-9.0, -9.0, 0.0]),
            np.array([1.0, 0.0, 0.0]),
            np.array([0.0, 1.0, 0.0]),
            18.0,
            13.0,
            (0.62, 0.58, 0.52),
        ),
        _vertical_plane("back_facade", (-5.0, 4.0), (5.0, 4.0), 0.0, 5.0, (0.85, 0.72, 0.58)),
        _vertical_plane("left_facade", tuple(left_end), (-5.0, 4.0), 0.0, 4.0, (0.70, 0.74, 0.80)),
        _vertical_plane("right_facade", (5.0, 4.0), tuple(right_end), 0.0, 4.5, (0.78, 0.62, 0.55)),
        Plane("ramp", np.array([1.2, -0.2, 0.0]), ramp_u, ramp_v, 2.6, 2.0, (0.60, 0.66, 0.56)),
        _vertical_plane("panel", tuple(panel_start), tuple(panel_end), 0.3, 2.2, (0.82, 0.80, 0.70)),
    ]
    return planes[:num_planes]


def scene_extent(planes: list[Plane]) -> tuple[np.ndarray, np.ndarray, float]:
    """Bounding box (min, max) of the planes and its diagonal."""
    corners = np.concatenate([p.corners() for p in planes])
    low, high = corners.min(axis=0), corners.max(axis=0)
    return low, high, float(np.linalg.norm(high - low))


@dataclass(frozen=True)
class StreetPath:
    """Centre line of the street: arc length s, positions (x, y), heading (rad)."""

    s: np.ndarray
    xy: np.ndarray
    heading: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def position(self, s: float) -> np.ndarray:
        return np.array([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])])

    def heading_at(self, s: float) -> float:
        return float(np.interp(s, self.s, self.heading))

    def left(self, s: float) -> np.ndarray:
        """Horizontal unit normal to the left of the walking direction."""
        h = self.heading_at(s)
        return np.array([-np.sin(h), np.cos(h)])


def street_layout(options: SyntheticOptions) -> tuple[StreetPath, list[Plane]]:
    """Centre line and planes of the street preset (facades, side walls, ground)."""
    rng = _rng(options.seed, 3)
    n = options.street_facades
    widths = rng.uniform(*kFacadeWidth, n)
    heights = rng.uniform(*kFacadeHeight, n)
    setbacks = rng.uniform(*kFacadeSetback, n)
    tints = rng.uniform(0.5, 0.9, (n, 3))
    amplitudes = np.radians(rng.uniform(*kHeadingAmplitudeDeg, 2))
    wavelengths = rng.uniform(*kHeadingWavelength, 2)
    phases = rng.uniform(0.0, 2.0 * np.pi, 2)
    length = float(widths.sum())
    s = np.linspace(0.0, length, int(np.ceil(length / kPathStep)) + 1)
    heading = sum(a * np.sin(2.0 * np.pi * s / w + p) for a, w, p in zip(amplitudes, wavelengths, phases))
    heading = heading - heading[0]
    step = np.diff(s)
    mid = 0.5 * (heading[1:] + heading[:-1])
    xy = np.zeros((len(s), 2))
    xy[1:, 0] = np.cumsum(step * np.cos(mid))
    xy[1:, 1] = np.cumsum(step * np.sin(mid))
    path = StreetPath(s, xy, heading)

    starts = np.concatenate([[0.0], np.cumsum(widths)[:-1]])
    ends = [path.position(a + w) + setbacks[i] * path.left(a + w) for i, (a, w) in enumerate(zip(starts, widths))]
    begins = [path.position(a) + setbacks[i] * path.left(a) for i, a in enumerate(starts)]
    planes = []
    for i in range(n):
        tint = tuple(float(c) for c in tints[i])
        facade = _vertical_plane(f"facade_{i:03d}", begins[i], ends[i], 0.0, heights[i], tint)
        planes.append(facade)
        u = facade.axis_u
        toward_facade = np.array([-u[1], u[0], 0.0])
        depth = setbacks[i] + kGroundBehind
        origin = facade.origin - kGroundOverlap * u - depth * toward_facade
        origin[2] = kGroundStep * (i % 2)
        ground_tint = tuple(float(0.55 + 0.1 * c) for c in tints[i])
        planes.append(
            Plane(f"ground_{i:03d}", origin, u, toward_facade, facade.size_u + 2 * kGroundOverlap, depth, ground_tint)
        )
        if i + 1 < n and np.linalg.norm(begins[i + 1] - ends[i]) > kMinSideWall:
            wall_tint = tuple(float(0.9 * c) for c in tints[i])
            height = min(heights[i], heights[i + 1])
            planes.append(_vertical_plane(f"wall_{i:03d}", ends[i], begins[i + 1], 0.0, height, wall_tint))
    return path, planes


# ---------------------------------------------------------------- textures


def _smooth_upsample(grid: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Separable smoothstep interpolation of a coarse grid to rows x cols."""

    def weights(n_out, n_grid):
        x = (np.arange(n_out) + 0.5) * (n_grid - 1) / n_out
        i0 = np.minimum(np.floor(x).astype(np.int64), n_grid - 2)
        f = x - i0
        return i0, (f * f * (3.0 - 2.0 * f)).astype(np.float32)

    ic, fc = weights(cols, grid.shape[1])
    tmp = grid[:, ic] * (1.0 - fc) + grid[:, ic + 1] * fc
    ir, fr = weights(rows, grid.shape[0])
    return tmp[ir] * (1.0 - fr)[:, None] + tmp[ir + 1] * fr[:, None]


def make_texture(rng: np.random.Generator, rows: int, cols: int, texels_per_unit: float) -> np.ndarray:
    """Grey texture in [0, 1], float32, rows x cols: noise octaves + discs + rectangles.

    Feature sizes and densities are defined in world units, so every plane
    carries features of the same physical sizes and the texture statistics do
    not depend on the resolution. The random draws do (grid shapes depend on
    rows and cols): another texture_size gives another texture realisation.
    """
    tex = np.zeros((rows, cols), dtype=np.float32)
    min_size = 1.5 / texels_per_unit  # nothing smaller than 1.5 texels
    # Value-noise octaves from kNoiseLargest world units down to 3 texels;
    # amplitude grows slowly with cell size (slightly red spectrum).
    cell = kNoiseLargest * texels_per_unit
    while cell >= 3.0:
        grid = rng.standard_normal((int(np.ceil(rows / cell)) + 2, int(np.ceil(cols / cell)) + 2)).astype(np.float32)
        tex += ((cell / texels_per_unit) ** 0.35) * _smooth_upsample(grid, rows, cols)
        cell /= 2.0
    tex -= tex.mean()
    tex *= 0.12 / max(float(tex.std()), 1e-6)
    tex += 0.5

    # Discs and rectangles with log-uniform sizes, random contrast, soft edges.
    area = rows * cols / texels_per_unit**2
    num_shapes = int(round(kShapesPerUnitArea * area))
    low, high = np.log(max(kShapeRadii[0], min_size)), np.log(max(kShapeRadii[1], 2.0 * min_size))
    radii = np.exp(rng.uniform(low, high, num_shapes)) * texels_per_unit
    centres = rng.uniform([0.0, 0.0], [rows, cols], (num_shapes, 2))
    values = rng.uniform(0.05, 0.95, num_shapes)
    opacity = rng.uniform(0.35, 1.0, num_shapes)
    is_rect = rng.random(num_shapes) < 0.3
    aspect = np.exp(rng.uniform(-0.9, 0.9, num_shapes))
    for k in range(num_shapes):
        r = radii[k]
        ry, rx = (r * aspect[k], r / aspect[k]) if is_rect[k] else (r, r)
        cy, cx = centres[k]
        y0, y1 = max(int(cy - ry - 1), 0), min(int(cy + ry + 2), rows)
        x0, x1 = max(int(cx - rx - 1), 0), min(int(cx + rx + 2), cols)
        if y0 >= y1 or x0 >= x1:
            continue
        yy = (np.arange(y0, y1, dtype=np.float32) + 0.5 - cy)[:, None]
        xx = (np.arange(x0, x1, dtype=np.float32) + 0.5 - cx)[None, :]
        if is_rect[k]:
            cover = np.clip(ry - np.abs(yy) + 0.5, 0, 1) * np.clip(rx - np.abs(xx) + 0.5, 0, 1)
        else:
            cover = np.clip(r - np.sqrt(yy * yy + xx * xx) + 0.5, 0, 1)
        cover *= opacity[k]
        patch = tex[y0:y1, x0:x1]
        patch += cover * (values[k] - patch)
    # Fine grain on top so that large flat shapes still carry some texture.
    grain_cell = max(kGrainSize * texels_per_unit, 2.0)
    grain = rng.standard_normal((int(rows / grain_cell) + 2, int(cols / grain_cell) + 2)).astype(np.float32)
    tex += 0.03 * _smooth_upsample(grain, rows, cols)
    return np.clip(tex, 0.0, 1.0)


def mip_pyramid(tex: np.ndarray) -> list[np.ndarray]:
    """Box-filtered pyramid down to a few texels."""
    levels = [tex]
    while min(levels[-1].shape) >= 8:
        t = levels[-1]
        r, c = t.shape[0] // 2 * 2, t.shape[1] // 2 * 2
        t = t[:r, :c]
        levels.append(0.25 * (t[0::2, 0::2] + t[1::2, 0::2] + t[0::2, 1::2] + t[1::2, 1::2]))
    return levels


def _bilinear(level: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear lookup at continuous texel coordinates (texel centres at integers), clamped."""
    rows, cols = level.shape
    x = np.clip(x, 0.0, cols - 1.0)
    y = np.clip(y, 0.0, rows - 1.0)
    x0 = np.minimum(x.astype(np.int64), cols - 2) if cols > 1 else np.zeros_like(x, dtype=np.int64)
    y0 = np.minimum(y.astype(np.int64), rows - 2) if rows > 1 else np.zeros_like(y, dtype=np.int64)
    fx, fy = x - x0, y - y0
    if rows > 1 and cols > 1:
        # x0 + 1 and y0 + 1 are inside the level: four gathers from the flat
        # array at one index (faster than 2-D fancy indexing, same values).
        flat, first = level.ravel(), y0 * cols + x0
        top = flat[first] * (1 - fx) + flat[first + 1] * fx
        bottom = flat[first + cols] * (1 - fx) + flat[first + cols + 1] * fx
        return top * (1 - fy) + bottom * fy
    x1, y1 = np.minimum(x0 + 1, cols - 1), np.minimum(y0 + 1, rows - 1)
    top = level[y0, x0] * (1 - fx) + level[y0, x1] * fx
    bottom = level[y1, x0] * (1 - fx) + level[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def sample_trilinear(pyramid: list[np.ndarray], s: np.ndarray, t: np.ndarray, lod: np.ndarray) -> np.ndarray:
    """Texture value at normalised coordinates s, t in [0, 1] and level of detail lod."""
    rows0, cols0 = pyramid[0].shape
    lod = np.clip(lod, 0.0, len(pyramid) - 1.0)
    base = np.minimum(np.floor(lod).astype(np.int64), len(pyramid) - 1)
    frac = lod - base
    out = np.empty(s.shape, dtype=np.float64)
    for level_index in np.unique(base):
        sel = base == level_index
        values = []
        for li in (level_index, min(level_index + 1, len(pyramid) - 1)):
            level = pyramid[li]
            # Level li covers the same [0, 1] range with level.shape texels.
            values.append(_bilinear(level, s[sel] * level.shape[1] - 0.5, t[sel] * level.shape[0] - 0.5))
        out[sel] = values[0] * (1 - frac[sel]) + values[1] * frac[sel]
    return out


# ---------------------------------------------------------------- cameras


def look_at(center: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """cam_from_world rotation of a camera at center looking at target (COLMAP axes)."""
    z = _unit(target - center)
    x = _unit(np.cross(z, np.asarray(up, dtype=np.float64)))
    y = np.cross(z, x)
    return np.stack([x, y, z])


def _axis_angle(rotvec: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(rotvec)
    if angle < 1e-15:
        return np.eye(3)
    k = rotvec / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _arc_position(a: float, num_mapping: int) -> np.ndarray:
    """Camera centre at arc parameter a in [0, num_mapping - 1]."""
    phi = np.radians(-kArcHalfSpanDeg + 2.0 * kArcHalfSpanDeg * a / (num_mapping - 1))
    height = kCameraHeight + 0.35 * np.sin(2.0 * np.pi * a / (num_mapping - 1) * 1.5)
    return np.array([kLookAt[0] + kArcRadius * np.sin(phi), kLookAt[1] - kArcRadius * np.cos(phi), height])


def _street_camera(path: StreetPath, s: float, offset: np.ndarray, yaw_deg: float, pitch_deg: float):
    """Centre and cam_from_world rotation of a street camera at arc length s,
    offset (left, up) from the eye point, yaw relative to facing the facades."""
    position = path.position(s) + offset[0] * path.left(s)
    center = np.array([position[0], position[1], kStreetCameraHeight + offset[1]])
    yaw = path.heading_at(s) + np.pi / 2 + np.radians(yaw_deg)
    pitch = np.radians(pitch_deg)
    view = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
    return center, look_at(center, center + view)


def street_camera_layout(options: SyntheticOptions, path: StreetPath) -> tuple[list[CameraPose], list[CameraPose]]:
    """Mapping cameras evenly along the street, kStreetMargin (or a quarter of
    the street) in from either end so that the first and last photos see
    facades across the whole frame; queries between neighbours with seeded
    perturbations."""
    rng = _rng(options.seed, 2)
    n = options.num_mapping
    margin = min(kStreetMargin, path.length / 4)
    spacing = (path.length - 2 * margin) / n

    def sweep(a: float) -> float:
        return kStreetYawDeg * np.sin(2.0 * np.pi * a / kStreetYawPeriod)

    mapping = []
    for k in range(n):
        offset = np.array([rng.uniform(-0.3, 0.3), 0.15 * np.sin(2.0 * np.pi * k / 23.0) + rng.uniform(-0.05, 0.05)])
        yaw = sweep(k) + rng.normal(0.0, 2.0)
        center, R = _street_camera(
            path, margin + (k + 0.5) * spacing, offset, yaw, kStreetPitchDeg + rng.uniform(-2.0, 2.0)
        )
        mapping.append(CameraPose(f"map_{k:03d}.jpg", R, -R @ center, float(rng.uniform(0.93, 1.07))))
    queries = []
    for q in range(options.num_queries):
        k = int(np.floor((q + 0.5) * (n - 1) / options.num_queries))
        a = k + 0.5 + rng.uniform(-0.15, 0.15)
        offset = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.15, 0.15)])
        yaw = sweep(a) + rng.normal(0.0, 4.0)
        center, R = _street_camera(
            path, margin + (a + 0.5) * spacing, offset, yaw, kStreetPitchDeg + rng.uniform(-3.0, 3.0)
        )
        R = _axis_angle(np.radians([0.0, 0.0, rng.normal(0.0, 1.5)])) @ R  # roll about the optical axis
        queries.append(CameraPose(f"query_{q:03d}.jpg", R, -R @ center, float(rng.uniform(0.93, 1.07))))
    return mapping, queries


def camera_layout(options: SyntheticOptions) -> tuple[list[CameraPose], list[CameraPose]]:
    """Mapping and query cameras of the preset. Courtyard: mapping cameras on
    an arc, queries between them with seeded perturbations."""
    if options.preset == "street":
        return street_camera_layout(options, street_layout(options)[0])
    rng = _rng(options.seed, 2)
    mapping = []
    for k in range(options.num_mapping):
        center = _arc_position(float(k), options.num_mapping)
        target = kLookAt + rng.uniform(-0.25, 0.25, 3)
        R = look_at(center, target)
        mapping.append(CameraPose(f"map_{k:03d}.jpg", R, -R @ center, float(rng.uniform(0.93, 1.07))))
    queries = []
    for q in range(options.num_queries):
        k = int(np.floor((q + 0.5) * (options.num_mapping - 1) / options.num_queries))
        a = k + 0.5 + rng.uniform(-0.15, 0.15)
        center = _arc_position(a, options.num_mapping) + rng.uniform(-0.25, 0.25, 3) * np.array([1.0, 1.0, 0.4])
        R = look_at(center, kLookAt + rng.uniform(-0.3, 0.3, 3))
        R = _axis_angle(np.radians(rng.normal(0.0, 1.5, 3))) @ R
        queries.append(CameraPose(f"query_{q:03d}.jpg", R, -R @ center, float(rng.uniform(0.93, 1.07))))
    return mapping, queries


# ---------------------------------------------------------------- rendering


def texture_shape(plane: Plane, texture_size: int) -> tuple[int, int]:
    """(rows, columns) of a plane's texture: texture_size along its longer side."""
    if plane.size_u >= plane.size_v:
        return max(int(round(texture_size * plane.size_v / plane.size_u)), 16), texture_size
    return texture_size, max(int(round(texture_size * plane.size_u / plane.size_v)), 16)


@dataclass
class Scene:
    """Planes and their texture pyramids. A pyramid that is None is built on
    first use by `texture(index)` (street preset: only the planes near the
    current photo are in memory, at most kTextureCacheBytes of them)."""

    planes: list[Plane]
    pyramids: list[list[np.ndarray] | None]
    texture: Callable[[int], np.ndarray] | None = None
    texture_size: int = 0
    cache_bytes: int = kTextureCacheBytes
    _recent: OrderedDict = dataclasses.field(default_factory=OrderedDict)

    def texture_shape(self, index: int) -> tuple[int, int]:
        if self.pyramids[index] is not None:
            return self.pyramids[index][0].shape
        return texture_shape(self.planes[index], self.texture_size)

    def acquire(self, indices: list[int]) -> None:
        """Make the pyramids of `indices` available; drop others beyond the budget."""
        for index in indices:
            if self.pyramids[index] is None:
                self.pyramids[index] = mip_pyramid(self.texture(index))
            self._recent[index] = sum(level.nbytes for level in self.pyramids[index])
            self._recent.move_to_end(index)
        if self.texture is None:
            return
        keep = set(indices)
        total = sum(self._recent.values())
        for index in list(self._recent):
            if total <= self.cache_bytes:
                break
            if index not in keep:
                total -= self._recent.pop(index)
                self.pyramids[index] = None


def plane_texture(options: SyntheticOptions, planes: list[Plane], index: int) -> np.ndarray:
    """The texture of plane `index`: its own seeded stream, so it does not
    depend on which other planes exist or in which order they are built."""
    rows, cols = texture_shape(planes[index], options.texture_size)
    return make_texture(_rng(options.seed, 1, index), rows, cols, cols / planes[index].size_u)


def scene_planes_of(options: SyntheticOptions) -> list[Plane]:
    if options.preset == "street":
        return street_layout(options)[1]
    return scene_planes(options.num_planes)


def build_scene(options: SyntheticOptions) -> Scene:
    """Courtyard: every texture now. Street: textures on demand (see Scene)."""
    planes = scene_planes_of(options)
    if options.preset == "street":
        return Scene(planes, [None] * len(planes), lambda k: plane_texture(options, planes, k), options.texture_size)
    return Scene(planes, [mip_pyramid(plane_texture(options, planes, k)) for k in range(len(planes))])


# Large (N, 3) products are written out instead of `@`: BLAS thread pools
# busy-wait and oversubscribe the shared cores for these tiny inner dimensions.
def _dot_rows(rows: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """rows @ vector for (N, 3) rows without BLAS."""
    return rows[:, 0] * vector[0] + rows[:, 1] * vector[1] + rows[:, 2] * vector[2]


def _rows_times(rows: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """rows @ matrix for (N, 3) rows and a 3x3 matrix without BLAS."""
    return np.stack([_dot_rows(rows, matrix[:, c]) for c in range(3)], axis=1)


def pixel_rays(pose: CameraPose, focal: float, cx: float, cy: float, u: np.ndarray, v: np.ndarray):
    """World ray origin and unit directions (N, 3) through COLMAP pixel coordinates u, v."""
    d_cam = np.stack([(u - cx) / focal, (v - cy) / focal, np.ones_like(u)], axis=-1)
    d_cam /= np.linalg.norm(d_cam, axis=-1, keepdims=True)
    return pose.center, _rows_times(d_cam, pose.rotation)  # rows: R^T d


def cast_rays(planes: list[Plane], origin: np.ndarray, dirs: np.ndarray, rays=None):
    """Nearest hit per ray: (plane index or -1, distance, a, b) with a, b in plane units.

    rays: optional {plane index: ray indices (sorted) or None for all rays};
    a plane is tested against those rays only, and planes missing from it
    not at all (the caller knows they cannot be hit, see visible_planes)."""
    n = dirs.shape[0]
    best = np.full(n, np.inf)
    index = np.full(n, -1, dtype=np.int64)
    hit_a = np.zeros(n)
    hit_b = np.zeros(n)
    for k, plane in enumerate(planes):
        if rays is not None and k not in rays:
            continue
        subset = None if rays is None else rays[k]
        axes = np.stack([plane.normal, plane.axis_u, plane.axis_v], axis=1)
        dn, du, dv = _rows_times(dirs if subset is None else dirs[subset], axes).T
        rel = origin - plane.origin
        on, ou, ov = rel @ axes
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -on / dn
        a = ou + t * du
        b = ov + t * dv
        hit = (
            (np.abs(dn) > 1e-12)
            & (t > 1e-6)
            & (t < (best if subset is None else best[subset]))
            & (a >= 0)
            & (a <= plane.size_u)
            & (b >= 0)
            & (b <= plane.size_v)
        )
        target = hit if subset is None else subset[hit]
        best[target] = t[hit]
        index[target] = k
        hit_a[target] = a[hit]
        hit_b[target] = b[hit]
    return index, best, hit_a, hit_b


def visible_planes(planes: list[Plane], pose: CameraPose, focal: float, width: int, height: int) -> dict:
    """{plane index: (first row, last row, first column, last column)} of the
    pixels that can see each plane: the bounding box of the plane's outline
    (clipped to the half space in front of the camera) in the image, one
    pixel wider on every side; planes outside the image are left out. Exact
    culling: a ray through any other pixel cannot hit the plane."""
    cx, cy = width / 2.0, height / 2.0
    boxes = {}
    for k, plane in enumerate(planes):
        corners = _rows_times(plane.corners(), pose.rotation.T) + pose.translation
        outline = []  # Sutherland-Hodgman clip of the quadrilateral to z >= kNearZ
        for a, b in zip(corners, np.roll(corners, -1, axis=0)):
            if a[2] >= kNearZ:
                outline.append(a)
            if (a[2] >= kNearZ) != (b[2] >= kNearZ):
                outline.append(a + (kNearZ - a[2]) / (b[2] - a[2]) * (b - a))
        if not outline:
            continue
        outline = np.array(outline)
        u = focal * outline[:, 0] / outline[:, 2] + cx
        v = focal * outline[:, 1] / outline[:, 2] + cy
        j0, j1 = np.floor(np.clip([u.min(), u.max()], -2.0, width + 2.0)).astype(int) + (-1, 1)
        i0, i1 = np.floor(np.clip([v.min(), v.max()], -2.0, height + 2.0)).astype(int) + (-1, 1)
        if j1 < 0 or i1 < 0 or j0 >= width or i0 >= height:
            continue
        boxes[k] = (max(i0, 0), min(i1, height - 1), max(j0, 0), min(j1, width - 1))
    return boxes


def _rays_in_boxes(boxes: dict, pixels: np.ndarray, width: int, samples_per_pixel: int) -> dict:
    """cast_rays' `rays` for the samples of `pixels` (row-major indices,
    consecutive): per plane the samples whose pixel is in its box (None: all)."""
    i, j = pixels // width, pixels % width
    rays = {}
    for k, (i0, i1, j0, j1) in boxes.items():
        inside = (i >= i0) & (i <= i1) & (j >= j0) & (j <= j1)
        if inside.all():
            rays[k] = None
        elif inside.any():
            first = np.flatnonzero(inside) * samples_per_pixel
            rays[k] = (first[:, None] + np.arange(samples_per_pixel)[None, :]).ravel()
    return rays


def _plane_shading(plane: Plane) -> float:
    """Lambertian shade of a plane under a fixed sun, two-sided."""
    sun = _unit([0.45, -0.55, 0.70])
    return 0.55 + 0.45 * abs(float(plane.normal @ sun))


def _sky(dirs: np.ndarray) -> np.ndarray:
    elevation = np.clip(dirs[:, 2] / 0.6, 0.0, 1.0)[:, None]
    horizon = np.array([0.86, 0.88, 0.90])
    zenith = np.array([0.42, 0.58, 0.84])
    return horizon * (1 - elevation) + zenith * elevation


def sample_coordinates(pixels: np.ndarray, width: int, S: int = kSupersampling) -> tuple[np.ndarray, np.ndarray]:
    """COLMAP coordinates (u, v) of the sub-pixel samples of row-major pixel indices.

    Pixel p = i * width + j gets S^2 samples on a regular grid centred on
    (j + 0.5, i + 0.5); samples are pixel-major (p, sub-row, sub-column).
    """
    offsets = (np.arange(S) + 0.5) / S
    j = (pixels % width).astype(np.float64)
    i = (pixels // width).astype(np.float64)
    u = np.broadcast_to(j[:, None, None] + offsets[None, None, :], (len(pixels), S, S))
    v = np.broadcast_to(i[:, None, None] + offsets[None, :, None], (len(pixels), S, S))
    return u.ravel(), v.ravel()


def render_image(scene: Scene, pose: CameraPose, options: SyntheticOptions) -> np.ndarray:
    """Render one photo as uint8 RGB (height, width, 3).

    Each plane is intersected only with the rays of the pixels in its image
    bounding box (visible_planes), so the cost grows with the image area the
    planes cover, not with the number of planes in the scene."""
    width, height, focal = options.width, options.height, options.focal
    cx, cy = width / 2.0, height / 2.0
    S = options.supersampling
    color = np.zeros((height * width, 3))
    pixels_per_chunk = max(kChunkRays // (S * S), 1)
    boxes = visible_planes(scene.planes, pose, focal, width, height)
    scene.acquire(list(boxes))
    shading = {k: _plane_shading(scene.planes[k]) for k in boxes}
    texels_per_unit = {k: scene.pyramids[k][0].shape[1] / scene.planes[k].size_u for k in boxes}
    tints = {k: np.array(scene.planes[k].tint) for k in boxes}
    for start in range(0, height * width, pixels_per_chunk):
        stop = min(start + pixels_per_chunk, height * width)
        pixels = np.arange(start, stop)
        u, v = sample_coordinates(pixels, width, S)
        origin, dirs = pixel_rays(pose, focal, cx, cy, u, v)
        rays = _rays_in_boxes(boxes, pixels, width, S * S)
        index, dist, a, b = cast_rays(scene.planes, origin, dirs, rays)
        samples = np.zeros((u.size, 3))
        miss = index < 0
        samples[miss] = _sky(dirs[miss])
        # Off-axis factor: linear angular size of a pixel shrinks with cos(alpha).
        cos_alpha = _dot_rows(dirs, pose.rotation[2])
        for k in sorted(rays):
            plane = scene.planes[k]
            # Mask over the chunk, or the (sorted) indices of the plane's hits.
            sel = index == k if rays[k] is None else rays[k][index[rays[k]] == k]
            if not np.any(sel if rays[k] is None else sel.size):
                continue
            cos_theta = np.maximum(np.abs(_dot_rows(dirs[sel], plane.normal)), 1e-3)
            minor = dist[sel] * cos_alpha[sel] / (focal * S)
            # Geometric mean of the footprint axes (minor and minor / cos_theta):
            # supersampling covers part of the anisotropy, full max would blur.
            footprint = minor / np.sqrt(cos_theta) * texels_per_unit[k]
            lod = np.log2(np.maximum(footprint, 1e-6))
            value = sample_trilinear(scene.pyramids[k], a[sel] / plane.size_u, 1.0 - b[sel] / plane.size_v, lod)
            samples[sel] = (value * shading[k])[:, None] * tints[k][None, :]
        color[start:stop] = samples.reshape(stop - start, S * S, 3).mean(axis=1)
    color *= pose.exposure
    # Display gamma so that the grey texture looks photo-like.
    srgb = np.clip(color, 0.0, 1.0) ** (1 / 1.6)
    return np.round(srgb.reshape(height, width, 3) * 255.0).astype(np.uint8)


# ---------------------------------------------------------------- output


def _atomic_save_jpeg(path: Path, pixels: np.ndarray, quality: int) -> None:
    with atomic_output(path) as tmp:
        Image.fromarray(pixels).save(tmp, format="JPEG", quality=quality)


def _remove_stale(folder: Path, prefix: str, keep: set[str]) -> None:
    for path in folder.glob(f"{prefix}_*.jpg"):
        if path.name not in keep:
            path.unlink()


def _pose_record(cam: CameraPose) -> Pose:
    return Pose(rotation_to_quaternion(cam.rotation), cam.translation.copy())


class _RenderRun:
    """Photos of one render: the scene, the jobs in order, and a progress
    counter shared by the render processes (inherited through fork)."""

    def __init__(self, scene: Scene, options: SyntheticOptions, jobs: list, started: float):
        self.scene, self.options, self.jobs, self.started = scene, options, jobs, started
        self.done = multiprocessing.get_context("fork").Value("i", 0)

    def render(self, indices) -> float:
        """Render and write jobs[indices] in order; returns the seconds spent."""
        seconds = 0.0
        for index in indices:
            folder, cam = self.jobs[index]
            image_started = time.perf_counter()
            pixels = render_image(self.scene, cam, self.options)
            _atomic_save_jpeg(folder / cam.name, pixels, self.options.jpeg_quality)
            seconds += time.perf_counter() - image_started
            with self.done.get_lock():
                self.done.value += 1
                count = self.done.value
            elapsed = time.perf_counter() - self.started
            LOGGER.info("rendered image %d/%d (%s, %.2f s elapsed)", count, len(self.jobs), cam.name, elapsed)
        return seconds


# The run a forked render process works on (set before the pool starts).
_RUN: _RenderRun | None = None


def _render_block(indices) -> float:
    return _RUN.render(indices)


def render_photos(run: _RenderRun, processes: int) -> float:
    """Render every job, in `processes` processes (fork) each taking one
    contiguous block of the jobs, so that a street texture is built by one
    process only (but at block borders); returns the seconds spent per photo,
    summed. The photos do not depend on the number of processes."""
    global _RUN
    processes = max(1, min(processes, len(run.jobs)))
    if processes == 1:
        return run.render(range(len(run.jobs)))
    run.scene.cache_bytes = max(run.scene.cache_bytes // processes, 1)
    _RUN = run
    try:
        with multiprocessing.get_context("fork").Pool(processes) as pool:
            return sum(pool.map(_render_block, np.array_split(np.arange(len(run.jobs)), processes), chunksize=1))
    finally:
        _RUN = None


def render_scene(options: SyntheticOptions, out_dir: Path, processes: int = 1) -> None:
    """Render all photos (in `processes` processes) and write the ground truth
    into out_dir (see module doc)."""
    out_dir = Path(out_dir)
    image_dir, query_dir, gt_dir = out_dir / "images", out_dir / "queries", out_dir / "gt"
    for folder in (image_dir, query_dir, gt_dir):
        folder.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    scene = build_scene(options)
    LOGGER.info("built %d textures in %.2f s", len(scene.planes), time.perf_counter() - started)
    path = street_layout(options)[0] if options.preset == "street" else None
    mapping, queries = street_camera_layout(options, path) if path else camera_layout(options)
    _remove_stale(image_dir, "map", {c.name for c in mapping})
    _remove_stale(query_dir, "query", {c.name for c in queries})
    total = len(mapping) + len(queries)
    jobs = [(image_dir, c) for c in mapping] + [(query_dir, c) for c in queries]
    if path is not None:
        # Along the street, so that each texture is built once (Scene.acquire).
        jobs.sort(key=lambda job: _path_parameter(path, job[1].center))
    render_started = time.perf_counter()
    render_seconds = render_photos(_RenderRun(scene, options, jobs, started), processes)
    LOGGER.info(
        "rendered %d images of %dx%d in %.1f s with %d process(es) (%.3f s per image and process, textures included)",
        total,
        options.width,
        options.height,
        time.perf_counter() - render_started,
        max(1, min(processes, total)),
        render_seconds / max(total, 1),
    )

    f = options.focal
    params = (f, f, options.width / 2.0, options.height / 2.0)
    cams = mapping + queries
    write_poses(gt_dir / "poses.txt", {c.name: _pose_record(c) for c in cams})
    write_intrinsics(
        gt_dir / "intrinsics.txt", {c.name: Camera("PINHOLE", options.width, options.height, params) for c in cams}
    )
    low, high, extent = scene_extent(scene.planes)
    description = {
        "format_version": kSceneFormatVersion,
        "frame": "world x right, y forward, z up; poses cam_from_world (COLMAP camera axes)",
        "extent": extent,
        "bbox_min": low.tolist(),
        "bbox_max": high.tolist(),
    }
    if path is None:
        description["look_at"] = kLookAt.tolist()
    else:
        every_metre = np.linspace(0.0, path.length, int(np.ceil(path.length)) + 1)
        description["street"] = {
            "length": path.length,
            "centre_line": [path.position(a).tolist() for a in every_metre],
            "facades": [p.name for p in scene.planes if p.name.startswith("facade_")],
        }
    description |= {
        "options": _described_options(options),
        "planes": [
            {
                "name": p.name,
                "origin": p.origin.tolist(),
                "axis_u": p.axis_u.tolist(),
                "axis_v": p.axis_v.tolist(),
                "size_u": p.size_u,
                "size_v": p.size_v,
                "normal": p.normal.tolist(),
                "corners": p.corners().tolist(),
                "texture_shape": list(scene.texture_shape(k)),
                "texture_convention": "texel column = a / size_u * cols, row = (1 - b / size_v) * rows",
            }
            for k, p in enumerate(scene.planes)
        ],
        "mapping": [c.name for c in mapping],
        "queries": [c.name for c in queries],
        "camera_centers": {c.name: c.center.tolist() for c in cams},
    }
    atomic_write_text(gt_dir / "scene.json", json.dumps(description, indent=2) + "\n")
    LOGGER.info("wrote %s in %.2f s", out_dir, time.perf_counter() - started)


def _path_parameter(path: StreetPath, point: np.ndarray) -> float:
    """Arc length of the centre-line sample nearest to a point."""
    return float(path.s[np.argmin(np.sum((path.xy - point[:2]) ** 2, axis=1))])


# Options added with the street preset: scene.json of a courtyard scene lists
# them only when they differ from their defaults (earlier scenes stay as written).
_kStreetFields = ("preset", "num_facades", "supersampling")


def _described_options(options: SyntheticOptions) -> dict:
    described = dataclasses.asdict(options)
    if options.preset == "courtyard":
        defaults = SyntheticOptions()
        for name in _kStreetFields:
            if described[name] == getattr(defaults, name):
                del described[name]
    return described


def main(options: SyntheticOptions, out_dir: Path, processes: int = 1) -> Path:
    render_scene(options, Path(out_dir), processes)
    return Path(out_dir)


def _parse_args(argv=None) -> tuple[SyntheticOptions, Path, int]:
    parser = argparse.ArgumentParser(description="Render the synthetic scene (photos + ground truth).")
    parser.add_argument("out_dir", type=Path, help="output folder (images/, queries/, gt/)")
    parser.add_argument("--threads", type=int, default=1, help="render processes (default: 1)")
    for field in dataclasses.fields(SyntheticOptions):
        parser.add_argument(
            "--" + field.name.replace("_", "-"),
            type=type(field.default),
            default=field.default,
            help=f"default: {field.default}",
        )
    args = parser.parse_args(argv)
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(SyntheticOptions)}
    return SyntheticOptions(**values), args.out_dir, args.threads


def _snakemake_out_dir(output) -> Path:
    """The scene root: `output.root`, or the parent of `output.images`.

    Named outputs other than the root must be the files this stage writes
    there (images, queries, poses, intrinsics, description); anything else is
    a rule/script mismatch and raises.
    """
    if hasattr(output, "root"):
        root = Path(output.root)
    elif hasattr(output, "images"):
        root = Path(output.images).parent
    else:
        raise ValueError("render_synthetic: the rule needs a named output `root` or `images`")
    expected = {
        "root": root,
        "images": root / "images",
        "queries": root / "queries",
        "poses": root / "gt" / "poses.txt",
        "intrinsics": root / "gt" / "intrinsics.txt",
        "description": root / "gt" / "scene.json",
    }
    for name in expected:
        if hasattr(output, name) and Path(getattr(output, name)) != expected[name]:
            raise ValueError(f"render_synthetic: output.{name} is {getattr(output, name)}, expected {expected[name]}")
    return root


def _run_snakemake(smk) -> None:
    """Entry of the Snakemake `script:` directive: log to snakemake.log[0]."""
    handler = logging.FileHandler(smk.log[0], mode="w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    LOGGER.addHandler(handler)
    LOGGER.setLevel(logging.INFO)
    try:
        options = SyntheticOptions(**dict(smk.params.options))
        main(options, _snakemake_out_dir(smk.output), getattr(smk, "threads", 1))
    except BaseException:
        LOGGER.exception("render_synthetic failed")
        raise
    finally:
        LOGGER.removeHandler(handler)
        handler.close()


if "snakemake" in globals():
    _run_snakemake(snakemake)  # noqa: F821
elif __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    options, out_dir, threads = _parse_args()
    main(options, out_dir, threads)
