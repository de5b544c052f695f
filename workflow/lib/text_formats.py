"""Readers and writers for the text formats in schemas/text_formats.md.

Poses are world-to-camera (cam_from_world): `name qw qx qy qz tx ty tz`.
Intrinsics are `name MODEL width height params...` with COLMAP models.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stage_io import atomic_output

# Number of parameters of each COLMAP camera model (colmap/sensor/models.h).
CAMERA_MODEL_NUM_PARAMS = {
    "SIMPLE_PINHOLE": 3,
    "PINHOLE": 4,
    "SIMPLE_RADIAL": 4,
    "RADIAL": 5,
    "OPENCV": 8,
    "OPENCV_FISHEYE": 8,
    "FULL_OPENCV": 12,
    "FOV": 5,
    "SIMPLE_RADIAL_FISHEYE": 4,
    "RADIAL_FISHEYE": 5,
    "THIN_PRISM_FISHEYE": 12,
}


class FormatError(ValueError):
    """A text file does not follow its documented format."""


@dataclass(frozen=True)
class Pose:
    """cam_from_world: x_cam = R(qvec) x_world + tvec, qvec = (w, x, y, z)."""

    qvec: np.ndarray
    tvec: np.ndarray

    def rotation(self) -> np.ndarray:
        return quaternion_to_rotation(self.qvec)

    def center(self) -> np.ndarray:
        """Camera centre in world coordinates."""
        return -self.rotation().T @ self.tvec


@dataclass(frozen=True)
class Camera:
    model: str
    width: int
    height: int
    params: tuple[float, ...]


def quaternion_to_rotation(qvec: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(qvec, dtype=np.float64) / np.linalg.norm(qvec)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 for a rotation matrix."""
    R = np.asarray(R, dtype=np.float64)
    # Shepperd's method: pick the largest diagonal term for stability.
    trace = np.trace(R)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def _data_lines(path: Path):
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise FormatError(f"{path}: cannot read: {err.strerror}") from err
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise FormatError(
            f"{path}: not a UTF-8 text file (byte 0x{data[err.start]:02x} at offset {err.start})"
        ) from None
    if "\x00" in text:
        raise FormatError(f"{path}: not a text file (NUL byte at offset {text.index(chr(0))})")
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            yield number, stripped.split()


def read_poses(path: Path) -> dict[str, Pose]:
    poses: dict[str, Pose] = {}
    for number, fields in _data_lines(path):
        if len(fields) != 8:
            raise FormatError(f"{path}:{number}: expected 'name qw qx qy qz tx ty tz' (8 fields), got {len(fields)}")
        try:
            values = np.array([float(v) for v in fields[1:]])
        except ValueError as err:
            raise FormatError(f"{path}:{number}: {err}") from err
        if not np.all(np.isfinite(values)):
            raise FormatError(f"{path}:{number}: non-finite value in pose of {fields[0]}")
        norm = np.linalg.norm(values[:4])
        if abs(norm - 1.0) > 1e-3:
            raise FormatError(f"{path}:{number}: quaternion of {fields[0]} has norm {norm:.6f}, expected 1")
        if fields[0] in poses:
            raise FormatError(f"{path}:{number}: duplicate image name {fields[0]}")
        poses[fields[0]] = Pose(values[:4] / norm, values[4:])
    return poses


def read_intrinsics(path: Path) -> dict[str, Camera]:
    cameras: dict[str, Camera] = {}
    for number, fields in _data_lines(path):
        if len(fields) < 4:
            raise FormatError(f"{path}:{number}: expected 'name MODEL width height params...'")
        name, model = fields[0], fields[1]
        if model not in CAMERA_MODEL_NUM_PARAMS:
            raise FormatError(
                f"{path}:{number}: unknown camera model {model!r}; known: {', '.join(CAMERA_MODEL_NUM_PARAMS)}"
            )
        expected = CAMERA_MODEL_NUM_PARAMS[model]
        if len(fields) - 4 != expected:
            raise FormatError(f"{path}:{number}: {model} takes {expected} parameters, got {len(fields) - 4}")
        try:
            width, height = int(fields[2]), int(fields[3])
            params = tuple(float(v) for v in fields[4:])
        except ValueError as err:
            raise FormatError(f"{path}:{number}: {err}") from err
        if width <= 0 or height <= 0:
            raise FormatError(f"{path}:{number}: image size must be positive, got {width}x{height}")
        if name in cameras:
            raise FormatError(f"{path}:{number}: duplicate image name {name}")
        camera = Camera(model, width, height, params)
        problem = camera_problem(camera)
        if problem:
            raise FormatError(f"{path}:{number}: camera of {name}: {problem}")
        cameras[name] = camera
    return cameras


# COLMAP's own bounds for plausible cameras (IncrementalMapperOptions
# min_focal_length_ratio, max_focal_length_ratio, max_extra_param), which its
# mapper uses to reject cameras after bundle adjustment.
MIN_FOCAL_LENGTH_RATIO = 0.1
MAX_FOCAL_LENGTH_RATIO = 10.0
MAX_EXTRA_PARAM = 1.0
# Models whose distortion is a polynomial in the perspective radius: it must
# stay monotonic (invertible) from the principal point out to the image corners.
PERSPECTIVE_DISTORTION_MODELS = {"SIMPLE_RADIAL", "RADIAL", "OPENCV", "FULL_OPENCV"}


def camera_problem(camera: Camera) -> str | None:
    """Why a camera is implausible (None when it is fine): a non-finite
    parameter, a focal length outside COLMAP's [0.1, 10] x the longer image
    side, a principal point outside the image, a distortion parameter beyond
    COLMAP's |1|, or a distortion that folds back before the image corners
    (a model that maps two rays to one pixel cannot be undistorted)."""
    import pycolmap

    params = np.asarray(camera.params, dtype=np.float64)
    if not np.all(np.isfinite(params)):
        return f"non-finite parameter in {' '.join(f'{v:g}' for v in params)}"
    cam = pycolmap.Camera(model=camera.model, width=camera.width, height=camera.height, params=list(params))
    size = max(camera.width, camera.height)
    for index in cam.focal_length_idxs():
        focal = params[index]
        if not MIN_FOCAL_LENGTH_RATIO * size <= focal <= MAX_FOCAL_LENGTH_RATIO * size:
            return (
                f"focal length {focal:g} px is outside [{MIN_FOCAL_LENGTH_RATIO:g}, {MAX_FOCAL_LENGTH_RATIO:g}] "
                f"x the longer image side ({size} px)"
            )
    cx, cy = cam.principal_point_x, cam.principal_point_y
    if not (0 <= cx <= camera.width and 0 <= cy <= camera.height):
        return f"principal point ({cx:g}, {cy:g}) is outside the {camera.width}x{camera.height} image"
    for index in cam.extra_params_idxs():
        if abs(params[index]) > MAX_EXTRA_PARAM:
            return f"distortion parameter {params[index]:g} is beyond +-{MAX_EXTRA_PARAM:g}"
    if camera.model in PERSPECTIVE_DISTORTION_MODELS:
        principal = np.array([cx, cy])
        theta = np.linspace(0.0, np.radians(89.5), 4000)
        for corner in ([0, 0], [camera.width, 0], [0, camera.height], [camera.width, camera.height]):
            offset = np.asarray(corner, dtype=np.float64) - principal
            reach = np.linalg.norm(offset)
            if reach == 0:
                continue
            ray = offset / np.array([cam.focal_length_x, cam.focal_length_y])
            ray /= np.linalg.norm(ray)
            points = np.stack([np.sin(theta) * ray[0], np.sin(theta) * ray[1], np.cos(theta)], axis=1)
            radius = (cam.img_from_cam(points) - principal) @ (offset / reach)
            beyond = np.flatnonzero(~(radius < reach))  # NaN counts as beyond
            end = beyond[0] if len(beyond) else len(radius)
            if end == len(radius) or not np.all(np.diff(radius[: end + 1]) > 0):
                peak = np.nanmax(radius[: end + 1]) if end < len(radius) else np.nanmax(radius)
                return (
                    f"distortion folds back {peak:.0f} px from the principal point, before the image "
                    f"corner ({reach:.0f} px): not invertible inside the image"
                )
    return None


def read_name_list(path: Path) -> list[str]:
    names = [fields[0] for _, fields in _data_lines(path)]
    if len(set(names)) != len(names):
        raise FormatError(f"{path}: duplicate names in list")
    return names


def atomic_write_text(path: Path, text: str) -> None:
    """Write via a temporary file in the same folder, then rename."""
    with atomic_output(path) as tmp:
        tmp.write_text(text)


def format_poses(poses: dict[str, Pose]) -> str:
    """`name qw qx qy qz tx ty tz` lines, no header: hloc's and
    visuallocalization.net's readers take every line as a pose."""
    lines = []
    for name, pose in poses.items():
        values = " ".join(f"{v:.12g}" for v in (*pose.qvec, *pose.tvec))
        lines.append(f"{name} {values}")
    return "".join(line + "\n" for line in lines)


def format_intrinsics(cameras: dict[str, Camera]) -> str:
    lines = ["# name MODEL width height params..."]
    for name, cam in cameras.items():
        params = " ".join(f"{v:.12g}" for v in cam.params)
        lines.append(f"{name} {cam.model} {cam.width} {cam.height} {params}")
    return "\n".join(lines) + "\n"


def write_poses(path: Path, poses: dict[str, Pose]) -> None:
    atomic_write_text(path, format_poses(poses))


def write_intrinsics(path: Path, cameras: dict[str, Camera]) -> None:
    atomic_write_text(path, format_intrinsics(cameras))
