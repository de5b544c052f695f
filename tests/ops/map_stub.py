"""Smallest valid map.h5 (schemas/map_h5.md, no points) carrying test bytes in
its HDF5 user block, so that publishing tests can tell maps apart by content
while publish_map.map_problem accepts them.

    python map_stub.py OUT < content     (for the stand-in Snakefile's rules)
"""

import sys
from pathlib import Path

import h5py
import numpy as np

USERBLOCK = 512


def write_stub_map(path: Path, content: bytes, format_version: int = 4) -> Path:
    if len(content) > USERBLOCK:
        raise ValueError("stub map content is limited to 512 bytes")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w", userblock_size=USERBLOCK) as f:
        f.attrs["format_version"] = np.int64(format_version)
        f.attrs["checksums"] = " ".join(
            f"{name}=fnv1a64:0123456789abcdef" for name in ("scene", "descriptors", "words", "vocabulary")
        )
        f.attrs["vocabulary_id"] = "stub"
        f.attrs["vocabulary_num_words"] = np.int64(10)
        shapes = {
            "full/xyz": ("f4", (0, 3)), "full/descriptor": ("u1", (0, 128)), "full/word": ("u1", (0,)),
            "full/num_images": ("u1", (0,)), "full/image_index": ("u1", (0,)), "full/point_id": ("u1", (0,)),
            "compressed/xyz": ("f4", (0, 3)), "compressed/word": ("u1", (0,)), "compressed/point_id": ("u1", (0,)),
            "images/name": ("S8", (0,)),
        }  # fmt: skip
        if format_version == 2:  # float64 poses, camera row and id, the camera table
            shapes |= {
                "images/qvec": ("f8", (0, 4)), "images/tvec": ("f8", (0, 3)), "images/ids": ("u1", (0, 2)),
                "images/camera_size": ("u2", (0, 3)), "images/camera_params": ("f8", (0, 4)),
                "images/camera_model": ("S8", (0,)),
            }  # fmt: skip
        else:
            shapes |= {"images/qvec": ("f4", (0, 4)), "images/tvec": ("f4", (0, 3)), "images/image_id": ("u1", (0,))}
        for name, (dtype, shape) in shapes.items():
            f.create_dataset(name, data=np.zeros(shape, dtype=dtype))
    with open(path, "r+b") as handle:
        handle.write(content)
    return path


def stub_content(path: Path) -> bytes:
    """The bytes write_stub_map put in the user block."""
    return Path(path).read_bytes()[:USERBLOCK].rstrip(b"\0")


if __name__ == "__main__":
    write_stub_map(Path(sys.argv[1]), sys.stdin.buffer.read())
