"""SIFT features of one photo with the mapping settings (pycolmap underneath).

`extract_features` does what the workflow's query extraction does for each
photo (workflow/scripts/extract_query_features.py, through COLMAP's feature
extractor): read as grey, downscale so that the larger side is at most
`sfm.max_image_size`, SIFT with `sfm.max_num_features`, keypoints rescaled to
the original pixels, descriptors in COLMAP's uint8 form; the camera is
COLMAP's (SIMPLE_RADIAL, EXIF focal when the photo has one, else 1.2 x the
larger side, `guessed`). Defaults: the `sfm` block of the config schema.

pycolmap's extractor holds the GIL while it runs; a service should call this
in a process pool (hybridmap.service does).
"""

from __future__ import annotations

import dataclasses
import io
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .api import Camera, block_defaults

# Decoding limit: PIL's decompression-bomb guard at this many pixels.
DEFAULT_MAX_PIXELS = 40_000_000


@dataclasses.dataclass(frozen=True)
class FeatureOptions:
    """SIFT settings of the mapping images (config block `sfm`; defaults there)."""

    max_image_size: int
    max_num_features: int

    @classmethod
    def from_config(cls, block: dict[str, Any] | None = None, **keys: Any) -> "FeatureOptions":
        defaults = block_defaults("sfm")
        merged = {name: defaults[name] for name in ("max_image_size", "max_num_features")}
        merged.update({k: v for k, v in (block or {}).items() if k in merged})
        merged.update(keys)
        options = cls(**merged)
        if options.max_image_size <= 0 or options.max_num_features <= 0:
            raise ValueError(f"sfm.max_image_size and sfm.max_num_features must be positive, got {options}")
        return options


@dataclasses.dataclass(frozen=True)
class Features:
    """SIFT features of one image, in the image's original pixels."""

    keypoints: np.ndarray    # [N, 2] float32, COLMAP convention
    descriptors: np.ndarray  # [N, 128] uint8
    scale: np.ndarray        # [N] float32 pixels
    orientation: np.ndarray  # [N] float32 radians
    camera: Camera
    width: int
    height: int

    def __len__(self) -> int:
        return len(self.keypoints)


class ImageError(ValueError):
    """The input is not a decodable JPEG / PNG image, or is too large."""


_EXTRACTORS: dict[FeatureOptions, Any] = {}


def _extractor(options: FeatureOptions) -> Any:
    import pycolmap

    if options not in _EXTRACTORS:
        extraction = pycolmap.FeatureExtractionOptions()
        extraction.max_image_size = options.max_image_size
        extraction.sift.max_num_features = options.max_num_features
        extraction.num_threads = 1
        extraction.use_gpu = False
        _EXTRACTORS[options] = pycolmap.FeatureExtractor.create(extraction, pycolmap.Device.cpu)
    return _EXTRACTORS[options]


def check_image(data: bytes, max_pixels: int = DEFAULT_MAX_PIXELS) -> tuple[str, int, int]:
    """(format, width, height) of a JPEG or PNG given as bytes, from its
    header only. Raises ImageError with a one-line reason."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as image:
            fmt, (width, height) = image.format, image.size
    except (UnidentifiedImageError, OSError, ValueError, Image.DecompressionBombError) as err:
        raise ImageError(f"not a JPEG or PNG image ({type(err).__name__})") from None
    if fmt not in ("JPEG", "PNG", "MPO"):
        raise ImageError(f"not a JPEG or PNG image (got {fmt})")
    if width * height > max_pixels:
        raise ImageError(f"image too large: {width}x{height} = {width * height} pixels > {max_pixels}")
    return fmt, width, height


def _read_bitmap(path: Path) -> Any:
    import pycolmap

    bitmap = pycolmap.Bitmap.read(str(path), False)
    if bitmap is None:
        raise ImageError(f"cannot decode image {path.name}")
    return bitmap


def _scale_orientation(keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a11, a12, a21, a22 = keypoints[:, 2], keypoints[:, 3], keypoints[:, 4], keypoints[:, 5]
    scale = 0.5 * (np.hypot(a11, a21) + np.hypot(a12, a22))
    return scale.astype(np.float32), np.arctan2(a21, a11).astype(np.float32)


def extract_features(image: str | os.PathLike | bytes | np.ndarray, options: FeatureOptions | None = None,
                     camera: Camera | None = None, max_pixels: int = DEFAULT_MAX_PIXELS, **keys: Any) -> Features:
    """SIFT features of `image` (a path, the bytes of a JPEG / PNG file, or a
    uint8 [H, W] grey / [H, W, 3] RGB array) with the mapping settings.

    options: FeatureOptions (default: the schema's `sfm` values); keyword
             overrides max_image_size=..., max_num_features=... also work
    camera:  the photo's camera if known; default COLMAP's (EXIF focal or guessed)

    Raises ImageError (a ValueError) for undecodable or oversized images."""
    import pycolmap

    options = options or FeatureOptions.from_config(**keys)
    if isinstance(image, np.ndarray):
        array = np.ascontiguousarray(image)
        if array.dtype != np.uint8 or array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] != 3):
            raise ImageError(f"image arrays must be uint8 [H, W] or [H, W, 3], got {array.dtype} {list(array.shape)}")
        if array.shape[0] * array.shape[1] > max_pixels:
            raise ImageError(f"image too large: {array.shape[1]}x{array.shape[0]} pixels > {max_pixels}")
        bitmap = pycolmap.Bitmap.from_array(array).clone_as_grey() if array.ndim == 3 else pycolmap.Bitmap.from_array(array)
    elif isinstance(image, (bytes, bytearray, memoryview)):
        check_image(bytes(image), max_pixels)
        tmp_dir = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
        with tempfile.NamedTemporaryFile(suffix=".img", dir=tmp_dir) as handle:
            handle.write(image)
            handle.flush()
            bitmap = _read_bitmap(Path(handle.name))
    else:
        path = Path(image)
        check_image(path.read_bytes(), max_pixels)
        bitmap = _read_bitmap(path)
    width, height = bitmap.width, bitmap.height
    focal = bitmap.exif_focal_length() if camera is None else None
    # COLMAP's extraction: downscale to max_image_size, rescale keypoints back.
    scaled = bitmap
    if max(width, height) > options.max_image_size:
        factor = options.max_image_size / max(width, height)
        new_width, new_height = int(width * factor), int(height * factor)
        scaled = bitmap.clone()
        scaled.rescale(new_width, new_height)
    keypoints, descriptors = _extractor(options).extract(scaled)
    if scaled is not bitmap:
        sx, sy = width / scaled.width, height / scaled.height
        for k in keypoints:
            k.rescale(sx, sy)
    kp = np.array([(k.x, k.y, k.a11, k.a12, k.a21, k.a22) for k in keypoints], dtype=np.float32).reshape(-1, 6)
    desc = np.asarray(descriptors.data, dtype=np.uint8).reshape(-1, 128)
    scale, orientation = _scale_orientation(kp)
    if camera is None:
        camera = Camera.guess(width, height, focal) if focal else Camera.guess(width, height)
    elif (camera.width, camera.height) != (width, height):
        raise ValueError(f"camera is {camera.width}x{camera.height} but the image is {width}x{height}")
    return Features(np.ascontiguousarray(kp[:, :2]), np.ascontiguousarray(desc), scale, orientation, camera,
                    width, height)
