"""The exhaustive reference reads the full points of every map format
localization reads (schemas/map_h5.md: 3, and 2, whose image table differs)."""

import h5py
import numpy as np
import pytest

from localize_exhaustive import load_map_points
from stage_io import StageError


def write_map_points(path, version: int, rows: int = 3):
    with h5py.File(path, "w") as f:
        f.attrs["format_version"] = np.int64(version)
        f["full/xyz"] = np.arange(rows * 3, dtype=np.float32).reshape(rows, 3)
        f["full/descriptor"] = np.full((rows, 128), 7, dtype=np.uint8)
    return path


@pytest.mark.parametrize("version", [2, 3])
def test_full_points_of_readable_formats(tmp_path, version):
    xyz, descriptors = load_map_points(write_map_points(tmp_path / "map.h5", version))
    assert xyz.dtype == np.float64 and xyz.shape == (3, 3) and xyz[2, 2] == 8.0
    assert descriptors.shape == (3, 128)


def test_an_old_format_names_the_file_and_the_versions(tmp_path):
    path = write_map_points(tmp_path / "old.h5", 1)
    with pytest.raises(StageError, match=rf"{path}: format_version is 1, expected 2 or 3"):
        load_map_points(path)
