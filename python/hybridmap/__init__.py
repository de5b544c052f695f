"""hybridmap: localize photos against compressed visual-localization maps.

    import hybridmap
    m = hybridmap.Map.open("maps/fountain/current")      # map + its vocabulary, validated
    features = hybridmap.extract_features("photo.jpg")   # SIFT with the mapping settings
    result = m.localize(features.keypoints, features.descriptors, features.camera)
    result.registered, result.cam_from_world.qvec, result.cam_from_world.tvec

The native core (module hybridmap._native, nanobind) is built by `make build`
into plugins/build/python/hybridmap/ (or $HYBRIDMAP_BUILD_DIR/python/hybridmap/),
which this package adds to its search path.
"""

import os as _os
from pathlib import Path as _Path

_REPO = _Path(__file__).resolve().parents[2]
_BUILD = _Path(_os.environ.get("HYBRIDMAP_BUILD_DIR", _REPO / "plugins" / "build"))
__path__.append(str(_BUILD / "python" / "hybridmap"))  # noqa: F821 - the package's own __path__

from .api import (  # noqa: E402
    Camera,
    InputError,
    Inliers,
    LocalizationOptions,
    LocalizationResult,
    Map,
    Pose,
    localization_options,
)
from .features import FeatureOptions, Features, extract_features  # noqa: E402

__all__ = [
    "Camera",
    "FeatureOptions",
    "Features",
    "InputError",
    "Inliers",
    "LocalizationOptions",
    "LocalizationResult",
    "Map",
    "Pose",
    "extract_features",
    "localization_options",
]
