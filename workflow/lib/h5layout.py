"""HDF5 helpers shared by the Python stages (layouts in schemas/*.md)."""

from pathlib import Path

import h5py
import numpy as np

CAMERA_PARAM_COLUMNS = 12
SCENE_FORMAT_VERSION = 1
QUERIES_FORMAT_VERSION = 1
# map.h5 formats localization reads (schemas/map_h5.md): 4 (positions on a
# 16-bit grid, or float32), 3 (float32 positions), and 2, whose image table
# has float64 poses and the database cameras.
MAP_FORMAT_VERSIONS = (2, 3, 4)
POSITION_GRID_LEVELS = 65536


class LayoutError(ValueError):
    """An HDF5 file does not follow its documented layout."""


def write_strings(group: h5py.Group, name: str, values) -> None:
    group.create_dataset(name, data=np.array(list(values), dtype=object), dtype=h5py.string_dtype())


def read_strings(group: h5py.Group, name: str) -> list[str]:
    """A string dataset as str; non-UTF-8 bytes are a LayoutError that shows them escaped."""
    values = []
    for index, value in enumerate(group[name][()]):
        if isinstance(value, bytes):
            try:
                value = value.decode()
            except UnicodeDecodeError:
                raise LayoutError(
                    f"{group.file.filename}: {group.name.rstrip('/')}/{name}[{index}] is not UTF-8 text: {value!r}"
                ) from None
        values.append(str(value))
    return values


def position_grid(f: h5py.File) -> tuple[np.ndarray, np.ndarray] | None:
    """A map's position grid (origin, step), from its attribute position_grid
    "origin=x,y,z step=x,y,z"; None when the map stores float32 positions."""
    text = f.attrs.get("position_grid")
    if text is None:
        return None
    text = text.decode() if isinstance(text, bytes) else str(text)
    try:
        pairs = dict(item.split("=", 1) for item in text.split())
        origin, step = (np.array([float(v) for v in pairs[key].split(",")]) for key in ("origin", "step"))
    except (KeyError, ValueError) as err:
        raise LayoutError(
            f"{f.filename}: attribute position_grid is {text!r}, expected origin=x,y,z step=x,y,z"
        ) from err
    if origin.shape != (3,) or step.shape != (3,) or not np.all(np.isfinite(origin)) or not np.all(step > 0):
        raise LayoutError(f"{f.filename}: attribute position_grid is {text!r}, expected finite values and steps > 0")
    return origin, step


def read_map_positions(f: h5py.File, name: str) -> np.ndarray:
    """[N, 3] float64 positions of map dataset `name` (full/xyz, compressed/xyz):
    uint16 grid coordinates on the map's position_grid, or float32."""
    dataset = f[name]
    grid = position_grid(f)
    if grid is None:
        if dataset.dtype.kind != "f":
            raise LayoutError(f"{f.filename}: {name} has dtype {dataset.dtype}, expected float32 (no position_grid)")
        return dataset[()].astype(np.float64)
    if dataset.dtype != np.uint16:
        raise LayoutError(f"{f.filename}: {name} has dtype {dataset.dtype}, expected uint16 on the position_grid")
    origin, step = grid
    return origin + step * dataset[()].astype(np.float64)


def padded_params(params_list) -> tuple[np.ndarray, np.ndarray]:
    """Camera parameter rows padded with NaN to 12 columns, and their counts."""
    padded = np.full((len(params_list), CAMERA_PARAM_COLUMNS), np.nan)
    counts = np.zeros(len(params_list), dtype=np.int32)
    for row, params in enumerate(params_list):
        padded[row, : len(params)] = params
        counts[row] = len(params)
    return padded, counts


def csr_offsets(counts) -> np.ndarray:
    offsets = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(np.asarray(counts, dtype=np.int64), out=offsets[1:])
    return offsets


def open_checked(path: Path, version: int | tuple[int, ...], required: list[str]) -> h5py.File:
    """Opens an HDF5 file for reading and checks its version (one, or any of
    several) and datasets."""
    try:
        handle = h5py.File(path, "r")
    except OSError as err:
        raise LayoutError(f"{path}: not a readable HDF5 file ({err})") from err
    found = handle.attrs.get("format_version")
    versions = version if isinstance(version, tuple) else (version,)
    if found not in versions:
        handle.close()
        expected = " or ".join(str(v) for v in versions)
        raise LayoutError(f"{path}: format_version is {found}, expected {expected}")
    missing = [name for name in required if name not in handle]
    if missing:
        handle.close()
        raise LayoutError(f"{path}: missing dataset(s) {', '.join(missing)}")
    return handle
