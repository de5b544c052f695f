"""Publishing of finished maps: versioned copies, an atomic `current` switch.

Layout under the publish folder (config `publish.dir`, default `maps`):

    maps/{scene}/{version}.h5             a published map, never modified
    maps/{scene}/{version}.vocabulary.h5  the vocabulary it localizes with
    maps/{scene}/{version}.json           its sidecar: checksums, sources, eval figures
    maps/{scene}/current                  symlink to the current {version}.h5

Each version carries its own copy of the vocabulary (the map's
`vocabulary_path`, relative to the root, or --vocabulary), so that a version
stays usable after the workflow retrains its vocabulary, and a rollback
brings back the vocabulary that goes with the map. A map that names a
vocabulary that is missing, or whose `vocabulary_id` differs, is refused.

`version` is the UTC time of publishing plus the start of the map's SHA-256,
e.g. `20261213T031500Z-3f2a9c0b71de`, so versions sort by time. A candidate
map replaces the current one only if its evaluation (eval.json:
`registered_fraction`, `recall`) is not worse than the published map's by
more than the configured margins; the switch is one `os.replace` of a
temporary symlink, so a reader sees either the old or the new map. The last
`keep` versions are kept. `verify` recomputes every checksum.

    publish_map.py publish --scene NAME --map results/NAME/map.h5 [--eval results/NAME/eval.json]
                           [--vocabulary results/_shared/vocabulary.h5]
    publish_map.py verify [--scene NAME ...]
    publish_map.py list [--scene NAME ...]
    publish_map.py rollback --scene NAME [--to VERSION]
"""

import argparse
import contextlib
import dataclasses
import datetime
import fcntl
import hashlib
import json
import math
import os
import re
import shutil
import socket
import sys
from pathlib import Path
from typing import Any, Iterator

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "workflow" / "lib"))
from config_defaults import block_defaults  # noqa: E402
from h5layout import MAP_FORMAT_VERSIONS, LayoutError, position_grid  # noqa: E402
from stage_io import StageError, atomic_output, get_logger, run_stage, setup_logging  # noqa: E402

SIDECAR_FORMAT_VERSION = 1
CURRENT = "current"
VOCABULARY_SUFFIX = ".vocabulary.h5"
LOCK_NAME = ".publish.lock"
CHUNK = 1 << 20
# Float noise in eval figures must not count as a drop.
EPSILON = 1e-9


@dataclasses.dataclass(frozen=True)
class PublishOptions:
    """The config's `publish` block (defaults: schemas/config.schema.yaml)."""

    dir: str
    keep: int
    max_registration_drop: float
    max_recall_drop: float

    @classmethod
    def from_config(cls, block: dict[str, Any] | None = None) -> "PublishOptions":
        merged = {**block_defaults("publish"), **(block or {})}
        unknown = sorted(set(merged) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(f"publish: unknown keys {unknown}")
        options = cls(**merged)
        options.check()
        return options

    def check(self) -> None:
        if not self.dir:
            raise ValueError("publish.dir must not be empty")
        if self.keep < 1:
            raise ValueError(f"publish.keep must be at least 1, got {self.keep}")
        for name in ("max_registration_drop", "max_recall_drop"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"publish.{name} must be in [0, 1], got {value}")


@dataclasses.dataclass(frozen=True)
class PublishResult:
    scene: str
    published: bool  # a new version became current
    current: str | None  # the current version after the call
    reason: str


@dataclasses.dataclass(frozen=True)
class Problem:
    scene: str
    version: str | None
    message: str


# ---------------------------------------------------------------- helpers


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(CHUNK):
            digest.update(block)
    return digest.hexdigest()


def make_version(checksum: str, now: datetime.datetime | None = None) -> str:
    now = now or datetime.datetime.now(datetime.timezone.utc)
    return f"{now.astimezone(datetime.timezone.utc):%Y%m%dT%H%M%SZ}-{checksum[:12]}"


def scene_dir(maps_dir: Path, scene: str) -> Path:
    return Path(maps_dir) / scene


def list_versions(directory: Path) -> list[str]:
    """Published versions (with a sidecar) of one scene, oldest first."""
    if not directory.is_dir():
        return []
    sidecars = [p for p in directory.glob("*.json") if not p.name.startswith(".")]
    # The time stamp has one-second resolution; the sidecar's mtime breaks ties.
    return [p.stem for p in sorted(sidecars, key=lambda p: (p.stem.split("-")[0], p.stat().st_mtime_ns))]


def current_version(directory: Path) -> str | None:
    link = directory / CURRENT
    if not link.is_symlink():
        return None
    return Path(os.readlink(link)).stem


def read_sidecar(directory: Path, version: str) -> dict[str, Any]:
    path = directory / f"{version}.json"
    try:
        with open(path) as handle:
            sidecar = json.load(handle)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise StageError(f"{path}: unreadable sidecar ({err})") from err
    if not isinstance(sidecar, dict) or not isinstance(sidecar.get("sha256"), str):
        raise StageError(f"{path}: unreadable sidecar (not an object with a sha256)")
    return sidecar


def load_eval(path: str | os.PathLike | None) -> dict[str, Any] | None:
    """The figures of eval.json that publishing compares, or None without one."""
    if path is None or not Path(path).is_file():
        return None
    try:
        with open(path) as handle:
            data = json.load(handle)
    except (OSError, json.JSONDecodeError) as err:
        raise StageError(f"{path}: unreadable evaluation ({err})") from err
    fraction = data.get("registered_fraction") if isinstance(data, dict) else None
    if not isinstance(fraction, (int, float)) or not 0.0 <= fraction <= 1.0:
        raise StageError(f"{path}: registered_fraction must be a number in [0, 1], got {fraction!r}")
    recall = data.get("recall", {})
    if not isinstance(recall, dict) or not all(
        isinstance(v, (int, float)) and math.isfinite(v) for v in recall.values()
    ):
        raise StageError(f"{path}: recall must map threshold names to numbers, got {recall!r}")
    return {"registered_fraction": float(fraction), "recall": {str(k): float(v) for k, v in recall.items()}}


# The map layouts publishing accepts (schemas/map_h5.md): every format
# localization reads (h5layout.MAP_FORMAT_VERSIONS), by version.
MAP_POINT_DATASETS = {  # name: (dtype kinds, itemsize or None for any, trailing shape)
    "full/xyz": ("f", 4, (3,)), "full/descriptor": ("u", 1, (128,)), "full/word": ("u", None, ()),
    "full/num_images": ("u", None, ()), "full/image_index": ("u", None, ()), "full/point_id": ("u", None, ()),
    "compressed/xyz": ("f", 4, (3,)), "compressed/word": ("u", None, ()), "compressed/point_id": ("u", None, ()),
}  # fmt: skip
# Format 4 maps with attribute position_grid store positions as uint16.
MAP_GRID_POSITIONS = {"full/xyz": ("u", 2, (3,)), "compressed/xyz": ("u", 2, (3,))}
MAP_IMAGE_DATASETS_V3 = {
    "images/name": ("S", None, ()), "images/qvec": ("f", 4, (4,)), "images/tvec": ("f", 4, (3,)),
    "images/image_id": ("u", None, ()),
}  # fmt: skip
MAP_IMAGE_DATASETS = {
    4: MAP_IMAGE_DATASETS_V3,
    3: MAP_IMAGE_DATASETS_V3,
    2: {
        "images/name": ("S", None, ()), "images/qvec": ("f", 8, (4,)), "images/tvec": ("f", 8, (3,)),
        "images/ids": ("u", None, (2,)), "images/camera_model": ("S", None, ()),
        "images/camera_size": ("u", None, (3,)), "images/camera_params": ("f", 8, None),
    },
}  # fmt: skip
assert set(MAP_IMAGE_DATASETS) == set(MAP_FORMAT_VERSIONS)
MAP_CHECKSUMS = ("scene", "descriptors", "words", "vocabulary")
CHECKSUM_PATTERN = re.compile(r"fnv1a64:[0-9a-f]{16}")


def _text_attribute(f, name: str) -> str | None:
    value = f.attrs.get(name)
    if isinstance(value, bytes):
        value = value.decode(errors="replace")
    elif hasattr(value, "item"):  # numpy fixed-length string scalar
        value = value.item().decode(errors="replace") if isinstance(value.item(), bytes) else str(value)
    return value if isinstance(value, str) and value else None


def vocabulary_file(directory: Path, version: str) -> Path:
    return directory / f"{version}{VOCABULARY_SUFFIX}"


def find_vocabulary(scene: str, map_path: Path, root: Path, vocabulary_path: str | os.PathLike | None) -> Path | None:
    """The vocabulary to publish with `map_path`: `vocabulary_path` if given,
    else the map's `vocabulary_path` attribute (absolute, or relative to
    `root`, the workflow's working directory). None for a map that names no
    vocabulary (test stand-ins); a named but missing vocabulary, or one whose
    vocabulary_id is not the map's, raises StageError."""
    import h5py

    with h5py.File(map_path, "r") as f:
        named = _text_attribute(f, "vocabulary_path")
        map_id = _text_attribute(f, "vocabulary_id")
    if vocabulary_path is None:
        if named is None:
            return None
        vocabulary_path = named if Path(named).is_absolute() else Path(root) / named
    path = Path(vocabulary_path)
    if not path.is_file():
        raise StageError(
            f"scene {scene}: vocabulary {path} of map {map_path} not found (a map cannot localize without it; "
            "give --vocabulary)"
        )
    try:
        with h5py.File(path, "r") as f:
            vocabulary_id = _text_attribute(f, "vocabulary_id")
    except OSError as err:
        raise StageError(f"scene {scene}: vocabulary {path} is not readable as HDF5 ({err})") from err
    if vocabulary_id != map_id:
        raise StageError(
            f"scene {scene}: vocabulary {path} has vocabulary_id {vocabulary_id!r}, but map {map_path} was "
            f"built with {map_id!r}"
        )
    return path


def map_problem(path: str | os.PathLike) -> str | None:
    """Why `path` is not a map that localization can use (None: it is one): an
    HDF5 file with a supported format_version, every dataset of
    schemas/map_h5.md with its dtype and shape and fully readable (a truncated
    file fails here), the input checksums and the vocabulary id recorded."""
    import h5py
    import numpy as np

    path = Path(path)
    try:
        if not h5py.is_hdf5(path):
            return f"{path} is not an HDF5 file (not a map, or truncated)"
        with h5py.File(path, "r") as f:
            version = f.attrs.get("format_version")
            if version is None:
                return f"{path} has no format_version attribute (not a map.h5)"
            if int(version) not in MAP_FORMAT_VERSIONS:
                return f"{path} has map format_version {int(version)}; supported: {MAP_FORMAT_VERSIONS}"
            if _text_attribute(f, "vocabulary_id") is None:
                return f"{path}: attribute vocabulary_id is missing or empty"
            checksums = dict(
                item.split("=", 1) for item in (_text_attribute(f, "checksums") or "").split() if "=" in item
            )
            for name in MAP_CHECKSUMS:
                value = checksums.get(name, "")
                if not CHECKSUM_PATTERN.fullmatch(value):
                    return f"{path}: checksum of {name} is {value!r} in attribute checksums, expected fnv1a64:<16 hex>"
            words = f.attrs.get("vocabulary_num_words")
            if words is None or int(words) <= 0:
                return f"{path}: attribute vocabulary_num_words is missing or not positive"
            rows = {}
            grid = int(version) >= 4 and "position_grid" in f.attrs
            if grid:
                try:
                    position_grid(f)
                except LayoutError as err:
                    return str(err)
            datasets = {
                **MAP_POINT_DATASETS,
                **(MAP_GRID_POSITIONS if grid else {}),
                **MAP_IMAGE_DATASETS[int(version)],
            }
            for name, (kind, size, trailing) in datasets.items():
                dataset = f.get(name)
                if not isinstance(dataset, h5py.Dataset):
                    return f"{path}: missing dataset {name} (not a map.h5)"
                dtype_ok = dataset.dtype.kind == kind and (size is None or dataset.dtype.itemsize == size)
                shape_ok = trailing is None or (dataset.ndim == 1 + len(trailing) and dataset.shape[1:] == trailing)
                if not dtype_ok or not shape_ok:
                    return f"{path}: dataset {name} has dtype {dataset.dtype} and shape {dataset.shape}"
                rows[name] = dataset.shape[0]
                dataset[()]  # reads every byte: truncation and corruption show here
            for group in ("full", "compressed"):
                if rows[f"{group}/point_id"] not in (0, rows[f"{group}/xyz"]):
                    return f"{path}: {group}/point_id has {rows[f'{group}/point_id']} rows for {rows[f'{group}/xyz']} points"
            if rows["full/num_images"] != rows["full/xyz"]:
                return f"{path}: full/num_images has {rows['full/num_images']} rows for {rows['full/xyz']} points"
            if int(np.sum(f["full/num_images"][()], dtype=np.int64)) != rows["full/image_index"]:
                return f"{path}: full/num_images does not add up to the rows of full/image_index"
    except (OSError, ValueError, KeyError, TypeError) as err:
        return f"{path}: unreadable as a map ({err})"
    return None


def regressions(
    candidate: dict[str, Any] | None, published: dict[str, Any] | None, options: PublishOptions
) -> list[str]:
    """Why `candidate` is worse than `published` beyond the margins (empty: not worse)."""
    if published is None:
        return []
    if candidate is None:
        return ["the published map has evaluation figures but the new map has no eval.json"]
    reasons = []
    drop = published["registered_fraction"] - candidate["registered_fraction"]
    if drop > options.max_registration_drop + EPSILON:
        reasons.append(
            f"registered fraction {candidate['registered_fraction']:.3f} < published "
            f"{published['registered_fraction']:.3f} - {options.max_registration_drop}"
        )
    for name, old in sorted(published.get("recall", {}).items()):
        new = candidate["recall"].get(name)
        if new is None:
            reasons.append(f"recall {name} missing (published {old:.3f})")
        elif old - new > options.max_recall_drop + EPSILON:
            reasons.append(f"recall {name} {new:.3f} < published {old:.3f} - {options.max_recall_drop}")
    return reasons


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def scene_lock(directory: Path) -> Iterator[None]:
    """Exclusive lock of one scene's publish folder (blocks until free)."""
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / LOCK_NAME, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def switch_current(directory: Path, version: str) -> None:
    """Point `current` at `{version}.h5` with one atomic rename."""
    tmp = directory / f".{CURRENT}.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)
    os.symlink(f"{version}.h5", tmp)
    os.replace(tmp, directory / CURRENT)
    _fsync_dir(directory)


def prune(directory: Path, keep: int) -> list[str]:
    """Delete all but the newest `keep` versions (never the current one) and
    temporary files that a killed publish left. Call with the scene lock held."""
    for stale in directory.glob(".*.tmp"):
        stale.unlink(missing_ok=True)
    current = current_version(directory)
    versions = list_versions(directory)
    removed = []
    for version in versions[: max(len(versions) - keep, 0)]:
        if version == current:
            continue
        (directory / f"{version}.h5").unlink(missing_ok=True)
        vocabulary_file(directory, version).unlink(missing_ok=True)
        (directory / f"{version}.json").unlink(missing_ok=True)
        removed.append(version)
    # Orphan maps and vocabularies without a sidecar (a publish killed before
    # its sidecar was renamed into place).
    for orphan in directory.glob("*.h5"):
        version = orphan.name.removesuffix(VOCABULARY_SUFFIX).removesuffix(".h5")
        if not orphan.name.startswith(".") and not (directory / f"{version}.json").exists():
            orphan.unlink(missing_ok=True)
    return removed


def version_problem(directory: Path, version: str, sidecar: dict[str, Any], tag: str = "") -> str | None:
    """Why a published version is not intact (None: its map and, when the
    sidecar records one, its vocabulary match their checksums); `tag` follows
    "checksum mismatch" in the message."""
    files = [(directory / f"{version}.h5", sidecar.get("sha256"))]
    if isinstance(sidecar.get("vocabulary"), dict):
        files.append((vocabulary_file(directory, version), sidecar["vocabulary"].get("sha256")))
    for path, expected in files:
        if not path.is_file():
            return f"{path} is missing"
        actual = sha256_of(path)
        if actual != expected:
            return f"{path}: checksum mismatch{tag}: expected {expected}, got {actual}"
    return None


# ---------------------------------------------------------------- stages


def publish(
    scene: str,
    map_path: str | os.PathLike,
    eval_path: str | os.PathLike | None,
    options: PublishOptions,
    root: str | os.PathLike = ".",
    force: bool = False,
    now: datetime.datetime | None = None,
    vocabulary_path: str | os.PathLike | None = None,
) -> PublishResult:
    """Publish `map_path` with its vocabulary (see find_vocabulary) as the
    scene's current map unless it is worse than the published one (see module
    doc). A refusal is a result, not an error; a missing map or vocabulary or
    an unreadable eval.json raises StageError."""
    logger = get_logger()
    map_path = Path(map_path)
    if not map_path.is_file() or map_path.stat().st_size == 0:
        raise StageError(f"scene {scene}: no map to publish at {map_path}")
    if eval_path is not None and Path(eval_path).is_file():
        if Path(eval_path).stat().st_mtime < map_path.stat().st_mtime:
            raise StageError(f"scene {scene}: {eval_path} is older than {map_path} (stale evaluation)")
    candidate_eval = load_eval(eval_path)
    problem = map_problem(map_path)
    if problem is not None:
        raise StageError(f"scene {scene}: not a valid map, not published: {problem}")
    vocabulary = find_vocabulary(scene, map_path, Path(root), vocabulary_path)
    if vocabulary is None:
        logger.warning("scene %s: map %s names no vocabulary; publishing the map alone", scene, map_path)
    directory = scene_dir(Path(root) / options.dir, scene)

    with scene_lock(directory):
        checksum = sha256_of(map_path)
        current = current_version(directory)
        published_eval = None
        if current is not None:
            # A current version whose sidecar is unreadable cannot be compared
            # against: publishing is blocked until it is resolved (rollback or
            # --force), never downgraded to a warning.
            try:
                sidecar = read_sidecar(directory, current)
            except StageError as err:
                if not force:
                    raise StageError(
                        f"scene {scene}: current version {current} is not verifiable ({err}); not publishing "
                        "until it is resolved (rollback --scene, or publish --force)"
                    ) from err
                sidecar = {}
            intact = bool(sidecar) and version_problem(directory, current, sidecar) is None
            if sidecar.get("sha256") == checksum and intact:
                return PublishResult(scene, False, current, "unchanged (same checksum as current)")
            if intact:
                published_eval = sidecar.get("eval")
            else:
                logger.warning("scene %s: current map %s is corrupt; replacing it", scene, current)
        if not force:
            reasons = regressions(candidate_eval, published_eval, options)
            if reasons:
                logger.warning("scene %s: refused, kept %s: %s", scene, current, "; ".join(reasons))
                return PublishResult(scene, False, current, "refused: " + "; ".join(reasons))

        version = make_version(checksum, now)
        target = directory / f"{version}.h5"
        # The map first, then its sidecar: a publish killed in between leaves
        # an orphan map without sidecar, which is no version and is pruned.
        with atomic_output(target) as tmp:
            shutil.copyfile(map_path, tmp)
            with open(tmp, "rb+") as handle:
                os.fsync(handle.fileno())
            if sha256_of(tmp) != checksum:
                raise StageError(f"scene {scene}: {map_path} changed while it was copied")
        vocabulary_record = None
        if vocabulary is not None:
            vocabulary_checksum = sha256_of(vocabulary)
            with atomic_output(vocabulary_file(directory, version)) as tmp:
                shutil.copyfile(vocabulary, tmp)
                with open(tmp, "rb+") as handle:
                    os.fsync(handle.fileno())
                if sha256_of(tmp) != vocabulary_checksum:
                    raise StageError(f"scene {scene}: {vocabulary} changed while it was copied")
            vocabulary_record = {
                "sha256": vocabulary_checksum,
                "size_bytes": vocabulary.stat().st_size,
                "source": str(vocabulary.resolve()),
            }
        sidecar = {
            "format_version": SIDECAR_FORMAT_VERSION,
            "scene": scene,
            "version": version,
            "sha256": checksum,
            "size_bytes": target.stat().st_size,
            "source": str(map_path.resolve()),
            "vocabulary": vocabulary_record,
            "source_mtime": datetime.datetime.fromtimestamp(map_path.stat().st_mtime, datetime.timezone.utc).isoformat(
                timespec="seconds"
            ),
            "eval": candidate_eval,
            "eval_source": str(Path(eval_path).resolve()) if candidate_eval is not None else None,
            "published_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "host": socket.gethostname(),
            "previous": current,
        }
        with atomic_output(directory / f"{version}.json") as sidecar_tmp:
            sidecar_tmp.write_text(json.dumps(sidecar, indent=2, sort_keys=True) + "\n")
        switch_current(directory, version)
        removed = prune(directory, options.keep)
        logger.info("scene %s: published %s (previous %s, pruned %d)", scene, version, current, len(removed))
        reason = "published" if current is None else f"published (previous {current})"
        return PublishResult(scene, True, version, reason)


def rollback(maps_dir: str | os.PathLike, scene: str, version: str | None = None) -> str:
    """Point `current` back at `version` (default: the version before the
    current one) after checking its checksum; returns the new current version."""
    directory = scene_dir(Path(maps_dir), scene)
    with scene_lock(directory):
        versions = list_versions(directory)
        current = current_version(directory)
        if version is None:
            older = versions[: versions.index(current)] if current in versions else versions
            if not older:
                raise StageError(f"scene {scene}: no version older than {current} in {directory}")
            version = older[-1]
        if version not in versions:
            raise StageError(f"scene {scene}: no published version {version} in {directory}")
        problem = version_problem(directory, version, read_sidecar(directory, version))
        if problem is not None:
            raise StageError(f"scene {scene}: version {version} is missing or corrupt ({problem}); not switching to it")
        switch_current(directory, version)
    get_logger().info("scene %s: current is now %s (was %s)", scene, version, current)
    return version


def published_scenes(maps_dir: Path) -> list[str]:
    if not maps_dir.is_dir():
        return []
    return sorted(p.name for p in maps_dir.iterdir() if p.is_dir() and not p.name.startswith("."))


def verify(maps_dir: str | os.PathLike, scenes: list[str] | None = None) -> list[Problem]:
    """Recompute every published map's checksum; return the problems found
    (a mismatch, a missing file, a dangling or missing `current`)."""
    maps_dir = Path(maps_dir)
    problems = []
    for scene in scenes or published_scenes(maps_dir):
        directory = scene_dir(maps_dir, scene)
        versions = list_versions(directory)
        current = current_version(directory)
        if not versions:
            problems.append(Problem(scene, None, f"no published version in {directory}"))
            continue
        if current is None:
            problems.append(Problem(scene, None, f"{directory / CURRENT} is missing"))
        elif current not in versions or not (directory / CURRENT).exists():
            problems.append(Problem(scene, current, f"{directory / CURRENT} points at a missing version"))
        for version in versions:
            try:
                sidecar = read_sidecar(directory, version)
            except StageError as err:
                problems.append(Problem(scene, version, str(err)))
                continue
            problem = version_problem(directory, version, sidecar, " (CURRENT)" if version == current else "")
            if problem is not None:
                problems.append(Problem(scene, version, problem))
    return problems


def describe(maps_dir: str | os.PathLike, scenes: list[str] | None = None) -> list[str]:
    """One line per published version, `*` marking the current one."""
    maps_dir = Path(maps_dir)
    lines = []
    for scene in scenes or published_scenes(maps_dir):
        directory = scene_dir(maps_dir, scene)
        current = current_version(directory)
        for version in list_versions(directory):
            try:
                sidecar = read_sidecar(directory, version)
            except StageError as err:
                lines.append(f"{'*' if version == current else ' '} {scene:<16} {version}  CORRUPT: {err}")
                continue
            figures = sidecar.get("eval") or {}
            if not isinstance(figures, dict):
                figures = {}
            registered = figures.get("registered_fraction")
            lines.append(
                f"{'*' if version == current else ' '} {scene:<16} {version}  {sidecar.get('size_bytes', 0):>12} B"
                f"  registered {'-' if registered is None else f'{registered:.3f}'}"
            )
    return lines


# ---------------------------------------------------------------- CLI


def options_from_args(args: argparse.Namespace) -> PublishOptions:
    block: dict[str, Any] = {}
    if args.config:
        with open(args.config) as handle:
            block = dict((yaml.safe_load(handle) or {}).get("publish") or {})
    for name in ("dir", "keep", "max_registration_drop", "max_recall_drop"):
        value = getattr(args, name)
        if value is not None:
            block[name] = value
    return PublishOptions.from_config(block)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", help="config file whose `publish:` block to use")
    parser.add_argument("--root", default=".", help="working directory the publish dir is relative to")
    parser.add_argument("--dir", help="publish folder (overrides publish.dir)")
    parser.add_argument("--keep", type=int, help="versions kept per scene (overrides publish.keep)")
    parser.add_argument("--max-registration-drop", type=float)
    parser.add_argument("--max-recall-drop", type=float)
    parser.add_argument("-v", "--verbose", action="store_true")
    commands = parser.add_subparsers(dest="command", required=True)
    publish_parser = commands.add_parser("publish", help="publish a finished map")
    publish_parser.add_argument("--scene", required=True)
    publish_parser.add_argument("--map", required=True, help="results/{scene}/map.h5")
    publish_parser.add_argument("--eval", help="results/{scene}/eval.json (when the scene has ground truth)")
    publish_parser.add_argument("--force", action="store_true", help="publish even if worse than the current map")
    publish_parser.add_argument(
        "--vocabulary", help="vocabulary.h5 to publish with the map (default: the map's vocabulary_path under --root)"
    )
    for name in ("verify", "list"):
        sub = commands.add_parser(name, help={"verify": "check every checksum", "list": "list versions"}[name])
        sub.add_argument("--scene", action="append", help="only this scene (repeatable)")
    rollback_parser = commands.add_parser("rollback", help="point current back at an older version")
    rollback_parser.add_argument("--scene", required=True)
    rollback_parser.add_argument("--to", help="version (default: the one before the current one)")
    args = parser.parse_args(argv)
    setup_logging(verbose=args.verbose)
    options = options_from_args(args)
    maps_dir = Path(args.root) / options.dir

    if args.command == "publish":
        result = run_stage(
            publish,
            args.scene,
            args.map,
            args.eval,
            options,
            root=args.root,
            force=args.force,
            vocabulary_path=args.vocabulary,
        )
        print(f"{result.scene}: {result.reason}; current {result.current}")
        return 0 if result.published or result.reason.startswith("unchanged") else 3
    if args.command == "verify":
        problems = verify(maps_dir, args.scene)
        for problem in problems:
            print(f"CORRUPT {problem.scene} {problem.version or '-'}: {problem.message}")
        if not problems:
            print(f"ok: every published map under {maps_dir} matches its checksum")
        return 1 if problems else 0
    if args.command == "rollback":
        print(f"{args.scene}: current {run_stage(rollback, maps_dir, args.scene, args.to)}")
        return 0
    lines = describe(maps_dir, args.scene)
    for line in lines:
        print(line)
    return 1 if any(" CORRUPT: " in line for line in lines) else 0


if __name__ == "__main__":
    sys.exit(main())
