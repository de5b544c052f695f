#!/usr/bin/env python3
"""How small the fixed part of map.h5 can be in HDF5: its format against leaner layouts.

A map's fixed bytes (attribute `fixed_bytes`: the file without points) are
the same for every budget of a scene, so on small scenes they decide how the
whole-map bytes of two methods compare (issue #13's ratio in map bytes). For
each given map.h5 this rewrites the map's fixed part (its root attributes, its
image table and empty point datasets) in several layouts, with the settings of
the project's writer (io/hdf5_small.h: latest file format, no metadata or
small-data aggregation blocks, no object times, compact attributes, no room
for dataset attributes; the two properties h5py does not expose are set
through the HDF5 library h5py loaded), and prints each file's size:

    format 4           the map's layout (13 datasets in 3 groups, 21 root attributes);
                       checks the rewrite against the map's own fixed_bytes
    compound tables    4 compound datasets at the root (images, full points, their
                       image lists, compressed points), the same 21 attributes
    packed counts      as compound tables, the 12 integer counts in one compound attribute
    no attributes      as compound tables, without any attribute (no format version,
                       scene, vocabulary id or checksums: not a usable map)
    image table only   one opaque uint8 dataset holding the image table's bytes, no
                       attributes, no point datasets: a bound no HDF5 map with the
                       image table goes below
    empty file         superblock and root group

Usage:
    .venv/bin/python tests/benchmarks/bench_fixed_bytes.py MAP.h5 [MAP.h5 ...]
    e.g. the hybrid maps at 1.5% of a bench_operating_point run:
    .venv/bin/python tests/benchmarks/bench_fixed_bytes.py /tmp/hybridmap-bench-operating-point/results/*/sweep/hybrid/0.015/map.h5

The last line is machine-readable: per layout the sizes in the order of the maps.
"""

import argparse
import ctypes
import glob
import os
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

LAYOUTS = ["format_4", "compound_tables", "packed_counts", "no_attributes", "image_table_only", "empty_file"]


def hdf5_library() -> ctypes.CDLL:
    """The libhdf5 h5py runs on (property list ids are only valid in that library)."""
    found = glob.glob(os.path.join(os.path.dirname(h5py.__file__), os.pardir, "h5py.libs", "libhdf5-*.so*"))
    if not found:
        sys.exit("h5py has no bundled libhdf5 (h5py.libs): this benchmark needs the h5py wheel")
    return ctypes.CDLL(found[0])


class SmallWriter:
    """h5py files and datasets with the project writer's size settings."""

    def __init__(self):
        self.lib = hdf5_library()

    def check(self, status: int, call: str) -> None:
        if status < 0:
            sys.exit(f"{call} failed")

    def create_file(self, path: Path) -> h5py.File:
        fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
        fapl.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
        fapl.set_meta_block_size(0)
        self.check(self.lib.H5Pset_small_data_block_size(ctypes.c_int64(fapl.id), ctypes.c_uint64(0)), "small data")
        fcpl = h5py.h5p.create(h5py.h5p.FILE_CREATE)
        self.check(
            self.lib.H5Pset_attr_phase_change(ctypes.c_int64(fcpl.id), ctypes.c_uint(256), ctypes.c_uint(256)),
            "attribute phase change",
        )
        return h5py.File(h5py.h5f.create(str(path).encode(), h5py.h5f.ACC_TRUNC, fapl=fapl, fcpl=fcpl))

    def dataset(self, group, name: str, dtype, shape, data=None) -> None:
        dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        dcpl.set_obj_track_times(False)
        self.check(self.lib.H5Pset_dset_no_attrs_hint(ctypes.c_int64(dcpl.id), ctypes.c_uint(1)), "no attrs hint")
        tid = h5py.h5t.py_create(np.dtype(dtype), logical=True)
        dataset = h5py.h5d.create(group.id, name.encode(), tid, h5py.h5s.create_simple(shape), dcpl=dcpl)
        if data is not None:
            dataset.write(h5py.h5s.ALL, h5py.h5s.ALL, np.ascontiguousarray(data))


def table_type(columns: dict) -> np.dtype:
    return np.dtype([(name, column.dtype, column.shape[1:]) for name, column in columns.items()])


def fixed_sizes(map_path: Path, writer: SmallWriter, tmp: Path) -> tuple[dict, dict]:
    """The map's fixed part in each layout: {layout: file bytes}, and facts about the map."""
    with h5py.File(map_path, "r") as f:
        attrs = dict(f.attrs)
        images = {k: f["images"][k][()] for k in f["images"]}
        # (dtype, trailing shape) of each point dataset, per group
        columns = {g: {k: (v.dtype, v.shape[1:]) for k, v in f[g].items()} for g in ("full", "compressed")}
    image_table = np.zeros(len(images["name"]), dtype=table_type(images))
    for name, column in images.items():
        image_table[name] = column
    full_columns = [(k, t, s) for k, (t, s) in columns["full"].items() if k != "image_index"]
    compressed_columns = [(k, t, s) for k, (t, s) in columns["compressed"].items()]
    counts = [k for k, v in attrs.items() if isinstance(v, (int, np.integer)) and k != "format_version"]

    def attributes(h, packed: bool = False) -> None:
        for name, value in attrs.items():
            if not (packed and name in counts):
                h.attrs[name] = value
        if packed:
            h.attrs["counts"] = np.array(tuple(attrs[k] for k in counts), dtype=[(k, "<i8") for k in counts])

    def format_4(h) -> None:
        attributes(h)
        for name, column in images.items():
            writer.dataset(h.require_group("images"), name, column.dtype, column.shape, column)
        for group, group_columns in columns.items():
            for name, (dtype, tail) in group_columns.items():
                writer.dataset(h.require_group(group), name, dtype, (0, *tail))

    def compound_tables(h) -> None:
        writer.dataset(h, "images", image_table.dtype, image_table.shape, image_table)
        writer.dataset(h, "full", full_columns, (0,))
        writer.dataset(h, "full_image_index", columns["full"]["image_index"][0], (0,))
        writer.dataset(h, "compressed", compressed_columns, (0,))

    def image_table_only(h) -> None:
        blob = np.frombuffer(image_table.tobytes(), dtype=np.uint8)
        writer.dataset(h, "map", blob.dtype, blob.shape, blob)

    layouts = {
        "format_4": format_4,
        "compound_tables": lambda h: (attributes(h), compound_tables(h)),
        "packed_counts": lambda h: (attributes(h, packed=True), compound_tables(h)),
        "no_attributes": compound_tables,
        "image_table_only": image_table_only,
        "empty_file": lambda h: None,
    }
    sizes = {}
    for layout in LAYOUTS:
        path = tmp / f"{layout}.h5"
        with writer.create_file(path) as h:
            layouts[layout](h)
        sizes[layout] = path.stat().st_size
    facts = {
        "scene": attrs["scene"].decode() if isinstance(attrs["scene"], bytes) else attrs["scene"],
        "fixed_bytes": int(attrs["fixed_bytes"]),
        "images": len(image_table),
        "image_table": image_table.nbytes,
    }
    return sizes, facts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("maps", nargs="+", type=Path, help="map.h5 files (format 4)")
    args = parser.parse_args()
    writer = SmallWriter()
    print(f"data: {len(args.maps)} maps; h5py {h5py.version.version} on HDF5 {h5py.version.hdf5_version}")
    print(f"{'scene':<10} {'images':>6} {'table B':>7} {'fixed B':>7} " + " ".join(f"{name:>16}" for name in LAYOUTS))
    table = {name: [] for name in LAYOUTS}
    with tempfile.TemporaryDirectory(prefix="bench-fixed-bytes-") as tmp:
        for map_path in args.maps:
            if not map_path.is_file():
                sys.exit(f"no map file {map_path}")
            sizes, facts = fixed_sizes(map_path, writer, Path(tmp))
            print(
                f"{facts['scene']:<10} {facts['images']:>6} {facts['image_table']:>7} {facts['fixed_bytes']:>7} "
                + " ".join(f"{sizes[name]:>16}" for name in LAYOUTS)
            )
            for name in LAYOUTS:
                table[name].append(sizes[name])
    print("(bytes; table B: the image table's raw bytes; fixed B: the map's fixed_bytes as compress measured it)")
    print(f"maps={len(args.maps)} " + " ".join(f"{name}={','.join(map(str, sizes))}" for name, sizes in table.items()))


if __name__ == "__main__":
    main()
