"""The Python API: maps, cameras, options and results around the native localizer.

`Map.open` reads a map.h5 and its vocabulary.h5 once (the native reader checks
every layout and the vocabulary's checksum against the map); `Map.localize`
runs the localize stage's own Localizer on one query's keypoints and
descriptors, so that a result equals the `localize` binary's on the same
query (tests/unit/test_api.py checks it). Native code runs without the GIL,
so one Map serves many threads.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import threading
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

try:
    from . import _native
except ImportError as err:  # not built yet
    raise ImportError(
        f"hybridmap's native module is not built ({err}); run `make build` "
        "(or set HYBRIDMAP_BUILD_DIR to the CMake build folder)"
    ) from err

_REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(_REPO / "workflow" / "lib"))
from config_defaults import block_defaults  # noqa: E402

InputError = _native.InputError
LocalizationOptions = _native.LocalizationOptions

DESCRIPTOR_SIZE = 128
CAMERA_SOURCES = ("known", "exif", "guessed")
# COLMAP's focal prior for a camera without EXIF focal length (x max side).
GUESSED_FOCAL_FACTOR = 1.2
# Names of every localization option: the config keys of block `localization`
# plus the word-assignment keys of block `vocabulary` (prefixed).
VOCABULARY_OPTION_KEYS = {"vocabulary_trees": "trees", "vocabulary_seed": "seed"}


def option_keys() -> list[str]:
    """Every LocalizationOptions attribute that mirrors a config key."""
    return sorted(block_defaults("localization")) + sorted(VOCABULARY_OPTION_KEYS)


def localization_options(
    localization: Mapping[str, Any] | None = None, vocabulary: Mapping[str, Any] | None = None, **keys: Any
) -> LocalizationOptions:
    """LocalizationOptions from config blocks (`localization:` and the
    `vocabulary:` keys trees / seed) and/or keyword overrides named like the
    attributes. Unknown keys raise ValueError naming them; values are checked."""
    options = LocalizationOptions()
    known = set(option_keys())
    values = dict(localization or {})
    for key, value in (vocabulary or {}).items():
        if f"vocabulary_{key}" in VOCABULARY_OPTION_KEYS:
            values[f"vocabulary_{key}"] = value
    values.update(keys)
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown localization options {unknown}")
    for key, value in values.items():
        try:
            setattr(options, key, value)
        except TypeError as err:
            raise ValueError(f"localization.{key}: {value!r} has the wrong type ({err})") from None
    options.check()
    return options


def options_dict(options: LocalizationOptions) -> dict[str, Any]:
    """Every option as {config key: value}."""
    return {key: getattr(options, key) for key in option_keys()}


@dataclasses.dataclass(frozen=True)
class Camera:
    """A COLMAP camera (model, size in pixels, parameters in COLMAP order) and
    where it comes from: `known` (calibrated), `exif` (focal from EXIF) or
    `guessed` (focal is only a prior; the localizer estimates it, P4Pf)."""

    model: str
    width: int
    height: int
    params: tuple[float, ...]
    source: str = "known"

    def __post_init__(self) -> None:
        if self.source not in CAMERA_SOURCES:
            raise ValueError(f"camera source must be one of {CAMERA_SOURCES}, got {self.source!r}")
        if (
            not (isinstance(self.width, (int, np.integer)) and isinstance(self.height, (int, np.integer)))
            or self.width <= 0
            or self.height <= 0
        ):
            raise ValueError(f"camera size must be positive integers, got {self.width!r}x{self.height!r}")
        object.__setattr__(self, "params", tuple(float(p) for p in self.params))
        if not all(math.isfinite(p) for p in self.params):
            raise ValueError("camera parameters must be finite numbers")

    @classmethod
    def guess(cls, width: int, height: int, focal_px: float | None = None, source: str | None = None) -> "Camera":
        """COLMAP's camera for a photo: SIMPLE_RADIAL with the principal point
        at the centre, focal `focal_px` (source `exif` by default) or
        1.2 x the larger side (source `guessed`)."""
        if focal_px is None:
            focal_px, source = GUESSED_FOCAL_FACTOR * max(width, height), source or "guessed"
        return cls(
            "SIMPLE_RADIAL", int(width), int(height), (float(focal_px), width / 2, height / 2, 0.0), source or "exif"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "width": self.width,
            "height": self.height,
            "params": list(self.params),
            "source": self.source,
        }


@dataclasses.dataclass(frozen=True)
class Pose:
    """A rigid transform `cam_from_world`: x_cam = R(qvec) x_world + tvec."""

    qvec: np.ndarray  # (w, x, y, z)
    tvec: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        w, x, y, z = self.qvec
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates, -R^T t."""
        return -self.rotation.T @ self.tvec

    def to_dict(self) -> dict[str, list[float]]:
        return {"qvec": [float(v) for v in self.qvec], "tvec": [float(v) for v in self.tvec]}


@dataclasses.dataclass(frozen=True)
class Inliers:
    """Inliers of the final pose, one per inlier query feature."""

    feature: np.ndarray  # [N] int32, rows of the query's keypoints
    keypoints: np.ndarray  # [N, 2] float32 pixels
    points3D: np.ndarray  # [N, 3] float64 world positions of the matched points

    def __len__(self) -> int:
        return len(self.feature)


@dataclasses.dataclass(frozen=True)
class LocalizationResult:
    """One query's result. A query that did not register is a result too
    (`registered` False; `error` says why when the query itself was bad)."""

    name: str
    registered: bool
    cam_from_world: Pose
    focal_px: float
    focal_known: bool
    num_features: int
    num_unique_matches: int
    num_multi_matches: int
    num_inliers: int
    num_unique_inliers: int  # inliers via a unique match (a full point)
    num_ransac_iterations: int
    inliers: Inliers
    timings: dict[str, float]  # milliseconds: words, matching, ransac, refinement, total
    error: str
    # Why a query that could be processed did not register ("inliers: 9 < 12",
    # "determinacy: ...", "ransac: no pose"); "" when registered or when `error` is set.
    rejection: str = ""

    def to_dict(self, with_inliers: bool = True) -> dict[str, Any]:
        out = {
            "name": self.name,
            "registered": self.registered,
            "cam_from_world": self.cam_from_world.to_dict() if self.registered else None,
            "camera_center": [float(v) for v in self.cam_from_world.center] if self.registered else None,
            "focal_px": float(self.focal_px) if self.registered else None,
            "focal_known": self.focal_known,
            "num_features": self.num_features,
            "num_unique_matches": self.num_unique_matches,
            "num_multi_matches": self.num_multi_matches,
            "num_inliers": self.num_inliers,
            "num_unique_inliers": self.num_unique_inliers,
            "num_ransac_iterations": self.num_ransac_iterations,
            "timings_ms": {k: round(v, 3) for k, v in self.timings.items()},
            "error": self.error or None,
            "rejection": self.rejection or None,
        }
        if with_inliers:
            out["inliers"] = {
                "feature": self.inliers.feature.tolist(),
                "keypoints": np.round(self.inliers.keypoints.astype(np.float64), 2).tolist(),
                "points3D": np.round(self.inliers.points3D, 4).tolist(),
            }
        return out


def _as_keypoints(keypoints: Any) -> np.ndarray:
    try:
        array = np.asarray(keypoints, dtype=np.float32)
    except (TypeError, ValueError) as err:
        raise ValueError(f"keypoints must be numbers, shape [N, 2] ({err})") from None
    if array.size == 0:
        array = array.reshape(0, 2)
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"keypoints must have shape [N, 2], got {list(array.shape)}")
    if not np.isfinite(array).all():
        raise ValueError("keypoints must be finite")
    return np.ascontiguousarray(array)


def _as_descriptors(descriptors: Any) -> np.ndarray:
    array = np.asarray(descriptors)
    if array.size == 0:
        array = array.reshape(0, DESCRIPTOR_SIZE)
    if array.ndim != 2:
        raise ValueError(f"descriptors must have shape [N, {DESCRIPTOR_SIZE}], got {list(array.shape)}")
    if array.shape[1] != DESCRIPTOR_SIZE:
        raise ValueError(f"descriptors must have {DESCRIPTOR_SIZE} columns (SIFT), got {array.shape[1]}")
    if array.dtype != np.uint8:
        if not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
            raise ValueError(f"descriptors must be uint8 SIFT values, got dtype {array.dtype}")
        if np.issubdtype(array.dtype, np.floating) and not np.array_equal(array, np.round(array)):
            raise ValueError(
                "descriptors must be integer SIFT values in [0, 255] (COLMAP's uint8), not normalised floats"
            )
        if array.size and (array.min() < 0 or array.max() > 255):
            raise ValueError("descriptors must be in [0, 255]")
        array = array.astype(np.uint8)
    return np.ascontiguousarray(array)


def _camera_from_keypoints(keypoints: np.ndarray) -> Camera:
    """Without a camera: a guessed one whose size covers the keypoints."""
    if len(keypoints) == 0:
        return Camera.guess(1, 1)
    width = max(1, int(math.ceil(float(keypoints[:, 0].max()))))
    height = max(1, int(math.ceil(float(keypoints[:, 1].max()))))
    return Camera.guess(width, height)


def version_of(path: Path) -> str:
    """A published map's version (file name without .h5, e.g.
    20261213T031500Z-3f2a9c0b71de) or the file name for any other map."""
    return path.name[:-3] if path.name.endswith(".h5") else path.name


def vocabulary_candidates(map_path: Path, vocabulary_path: str, root: Path | None = None) -> list[Path]:
    """Where the vocabulary of a map may be, in order: next to a published
    version (`{version}.vocabulary.h5`, `vocabulary.h5` in its folder), the
    map's `vocabulary_path` attribute if absolute, relative to `root`, to the
    working directory, and relative to the ancestors of the sidecar's
    `source` (the workflow's working directory that built the map)."""
    folder = map_path.parent
    candidates = [folder / f"{version_of(map_path)}.vocabulary.h5", folder / "vocabulary.h5"]
    if vocabulary_path:
        attribute = Path(vocabulary_path)
        if attribute.is_absolute():
            candidates.append(attribute)
        else:
            if root is not None:
                candidates.append(Path(root) / attribute)
            candidates.append(Path.cwd() / attribute)
            sidecar = folder / f"{version_of(map_path)}.json"
            if sidecar.is_file():
                import json

                try:
                    source = Path(json.loads(sidecar.read_text()).get("source") or "")
                except (OSError, ValueError):
                    source = Path()
                if source.is_absolute():
                    candidates.extend(ancestor / attribute for ancestor in source.parents)
            candidates.extend(ancestor / attribute for ancestor in map_path.resolve().parents)
    return candidates


def _vocabulary_attribute(map_path: Path) -> str:
    import h5py

    try:
        with h5py.File(map_path, "r") as f:
            value = f.attrs.get("vocabulary_path", "")
    except OSError as err:
        raise InputError(f"map '{map_path}': not a readable HDF5 file ({err})") from None
    return value.decode() if isinstance(value, bytes) else str(value)


def find_vocabulary(map_path: Path, root: Path | None = None) -> Path:
    """The first existing file of `vocabulary_candidates` for the map (a link
    is resolved first) and its `vocabulary_path` attribute. Raises InputError
    naming `map_path` as given when none is."""
    resolved = Path(map_path).resolve()
    attribute = _vocabulary_attribute(resolved)
    found = [c for c in vocabulary_candidates(resolved, attribute, root) if c.is_file()]
    if not found:
        raise InputError(f"map '{map_path}': vocabulary '{attribute}' not found (give vocabulary=...)")
    return found[0]


class Map:
    """A localization map (map.h5) with its vocabulary, loaded once.

    Open with `Map.open(path)`; `path` may be a published `maps/{scene}/current`
    link, which is resolved once, so the Map keeps the version it opened even
    if `current` is switched later. Thread-safe: `localize` may be called from
    many threads at once (native code runs without the GIL)."""

    def __init__(self, native: Any, path: Path, requested: Path):
        self._native = native
        self.path = path  # the resolved map file
        self.requested_path = requested
        self.version = version_of(path)
        self.size_bytes = path.stat().st_size
        self._default = _native.Localizer(native, LocalizationOptions())
        self._localizers: dict[tuple, Any] = {}
        self._lock = threading.Lock()
        self._top_down: dict[str, Any] | None = None

    @classmethod
    def open(
        cls, path: str | os.PathLike, vocabulary: str | os.PathLike | None = None, root: str | os.PathLike | None = None
    ) -> "Map":
        """Reads and validates `path` (map.h5 or a `current` link) and its
        vocabulary: `vocabulary` if given, else the first existing file of
        `vocabulary_candidates` (the native reader then checks its checksum
        against the map). Raises InputError (a ValueError) naming the file."""
        requested = Path(path)
        if not requested.exists():
            raise InputError(f"map '{requested}' does not exist")
        resolved = requested.resolve()
        if vocabulary is None:
            vocabulary = find_vocabulary(requested, Path(root) if root else None)
        native = _native.LoadedMap.open(str(resolved), str(vocabulary))
        return cls(native, resolved, requested)

    # ------------------------------------------------------------ properties
    @property
    def vocabulary_path(self) -> str:
        return self._native.vocabulary_path

    @property
    def scene(self) -> str:
        return self._native.scene

    @property
    def num_full_points(self) -> int:
        return self._native.num_full_points

    @property
    def num_compressed_points(self) -> int:
        return self._native.num_compressed_points

    @property
    def num_images(self) -> int:
        return self._native.num_images

    @property
    def num_points(self) -> int:
        return self.num_full_points + self.num_compressed_points

    def describe(self) -> dict[str, Any]:
        vocabulary_bytes = Path(self.vocabulary_path).stat().st_size if Path(self.vocabulary_path).is_file() else 0
        return {
            "version": self.version,
            "path": str(self.path),
            "bytes": self.size_bytes,
            "vocabulary_bytes": vocabulary_bytes,
            "points": self.num_points,
            "full_points": self.num_full_points,
            "compressed_points": self.num_compressed_points,
            "images": self.num_images,
            "method": self._native.method,
            "vocabulary_words": self._native.vocabulary_num_words,
        }

    def __repr__(self) -> str:
        return (
            f"Map({str(self.path)!r}, version={self.version!r}, full_points={self.num_full_points}, "
            f"compressed_points={self.num_compressed_points})"
        )

    # ------------------------------------------------------------ localization
    def localizer(self, options: LocalizationOptions | Mapping[str, Any] | None = None) -> Any:
        """The native Localizer for `options` (built once per distinct options)."""
        if options is None:
            return self._default
        if isinstance(options, Mapping):
            options = localization_options(**options)
        key = tuple(sorted(options_dict(options).items()))
        with self._lock:
            localizer = self._localizers.get(key)
        if localizer is None:
            localizer = _native.Localizer(self._native, options)
            with self._lock:
                if len(self._localizers) >= 8:
                    self._localizers.pop(next(iter(self._localizers)))
                localizer = self._localizers.setdefault(key, localizer)
        return localizer

    def localize(
        self,
        keypoints: Any,
        descriptors: Any,
        camera: Camera | None = None,
        options: LocalizationOptions | Mapping[str, Any] | None = None,
        name: str = "query",
        index: int = 0,
    ) -> LocalizationResult:
        """Localizes one query.

        keypoints:   [N, 2] pixels, COLMAP convention (top-left pixel centre at 0.5, 0.5)
        descriptors: [N, 128] SIFT in COLMAP's uint8 form (integers in [0, 255])
        camera:      a Camera; None = guessed (focal and principal point from the keypoints' extent)
        options:     LocalizationOptions or a dict of option keys; None = the schema defaults
        index:       the query's row in a queries.h5 (its RANSAC seed; 0 for a lone query)

        Raises ValueError with a one-line reason for malformed input; a query
        that does not register is a result with registered False."""
        if not 0 <= int(index) < 1 << 63:
            raise ValueError(f"index must be a row number >= 0, got {index}")
        kp = _as_keypoints(keypoints)
        desc = _as_descriptors(descriptors)
        if len(kp) != len(desc):
            raise ValueError(f"{len(kp)} keypoints but {len(desc)} descriptors")
        camera = camera or _camera_from_keypoints(kp)
        raw = self.localizer(options).localize(
            kp, desc, camera.model, camera.width, camera.height, list(camera.params), camera.source, name, int(index)
        )
        feature = raw.inlier_feature
        return LocalizationResult(
            name=raw.name,
            registered=raw.registered,
            cam_from_world=Pose(raw.qvec, raw.tvec),
            focal_px=raw.focal_px,
            focal_known=raw.focal_known,
            num_features=raw.num_features,
            num_unique_matches=raw.num_unique_matches,
            num_multi_matches=raw.num_multi_matches,
            num_inliers=raw.num_inliers,
            num_unique_inliers=raw.num_unique_inliers,
            num_ransac_iterations=raw.num_ransac_iterations,
            inliers=Inliers(feature, kp[feature] if len(feature) else np.zeros((0, 2), np.float32), raw.inlier_xyz),
            timings={
                "words": raw.ms_words,
                "matching": raw.ms_matching,
                "ransac": raw.ms_ransac,
                "refinement": raw.ms_refinement,
                "total": raw.ms_total,
            },
            error=raw.error,
            rejection=raw.rejection,
        )

    # ------------------------------------------------------------ top-down view
    def top_down(self, max_points: int = 4000) -> dict[str, Any]:
        """The map's top-down view as the map plot draws it
        (workflow/lib/top_down.py, workflow/scripts/plot_map.py): a 3x2 basis along the mean camera up,
        a sample of full and compressed points and the mapping cameras, all
        projected to 2D. Cached."""
        if self._top_down is None:
            self._top_down = _top_down_view(self._native, max_points)
        return self._top_down


def _top_down_view(native: Any, max_points: int) -> dict[str, Any]:
    from top_down import top_down_basis  # workflow/lib: the map plot's own projection

    qvec, tvec = np.asarray(native.image_qvec), np.asarray(native.image_tvec)
    rotations = [Pose(q, t).rotation for q, t in zip(qvec, tvec)]
    centres = np.array([-R.T @ t for R, t in zip(rotations, tvec)]).reshape(-1, 3)
    basis = top_down_basis(rotations, centres) if len(centres) else np.eye(3)[:, :2]
    rng = np.random.default_rng(0)

    def sample(points: np.ndarray) -> np.ndarray:
        if len(points) > max_points:
            points = points[np.sort(rng.choice(len(points), max_points, replace=False))]
        return np.round(points @ basis, 4)

    full, compressed = np.asarray(native.full_xyz), np.asarray(native.compressed_xyz)
    everything = np.concatenate([full, compressed]) if len(compressed) else full
    projected = everything @ basis if len(everything) else np.zeros((0, 2))
    lo, hi = np.percentile(projected, [1, 99], axis=0) if len(projected) else (np.zeros(2), np.ones(2))
    if len(centres):  # the mapping cameras stay in view
        lo, hi = np.minimum(lo, (centres @ basis).min(axis=0)), np.maximum(hi, (centres @ basis).max(axis=0))
    margin = 0.05 * max(float((hi - lo).max()), 1e-9)
    lo, hi = lo - margin, hi + margin
    directions = np.array([R[2] for R in rotations]).reshape(-1, 3) @ basis  # viewing direction (camera z)
    return {
        "basis": basis.T.round(6).tolist(),  # 2 x 3: world -> view
        "bounds": [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])],
        "full": sample(full).tolist(),
        "compressed": sample(compressed).tolist(),
        "cameras": {
            "centres": np.round(centres @ basis, 4).tolist(),
            "directions": np.round(directions, 4).tolist(),
            "names": list(native.image_names),
        },
    }


def iter_queries(path: str | os.PathLike) -> Iterable[tuple[int, str, Camera | None, np.ndarray, np.ndarray]]:
    """Rows of a queries.h5 (schemas/queries_h5.md): index, name, camera
    (None if unreadable), keypoints, descriptors."""
    import h5py

    with h5py.File(path, "r") as f:
        names = [n.decode() if isinstance(n, bytes) else n for n in f["queries/name"][()]]
        models = [m.decode() if isinstance(m, bytes) else m for m in f["queries/camera_model"][()]]
        sources = [s.decode() if isinstance(s, bytes) else s for s in f["queries/camera_source"][()]]
        width, height = f["queries/width"][()], f["queries/height"][()]
        params, num_params = f["queries/camera_params"][()], f["queries/camera_num_params"][()]
        offsets = f["features/offsets"][()]
        keypoints, descriptors = f["features/keypoint"][()], f["features/descriptor"][()]
    for q, name in enumerate(names):
        camera = None
        if sources[q] in CAMERA_SOURCES:
            camera = Camera(models[q], int(width[q]), int(height[q]), tuple(params[q, : num_params[q]]), sources[q])
        a, b = offsets[q], offsets[q + 1]
        yield q, name, camera, keypoints[a:b], descriptors[a:b]
