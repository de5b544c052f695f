"""The maps a service serves: every `maps/{scene}/current` (ops/publish_map.py),
followed as the nightly publish switches it. A folder without `current` but
with a `map.h5` (a workflow's `results/{scene}/map.h5`) is served too, and
followed when the workflow rewrites it (version `map.h5@<mtime>`).

A background thread polls each scene's `current` link (one readlink per scene
per interval). When it points at a new version, that version is loaded
completely (map, vocabulary, localizer, top-down view) while the old one goes
on serving; then the scene's entry is replaced by one assignment of an
immutable snapshot. A request takes the entry once and uses it to the end, so
it sees either the old or the new map, never a mix, and never fails because of
the switch; the old map is freed when its last request finishes. A version
that fails to load is reported (metrics, /healthz, /v1/scenes) and not retried
until `current` changes again; the previous version stays in service.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import threading
import time
from pathlib import Path
from typing import Callable

from ..api import Map

LOGGER = logging.getLogger("hybridmap.service")
CURRENT = "current"
PLAIN = "map.h5"  # a workflow results folder


@dataclasses.dataclass(frozen=True)
class LoadedScene:
    scene: str
    map: Map
    version: str
    loaded_at: float  # time.time()
    load_seconds: float
    target: tuple[str, int]  # (resolved file, mtime_ns) it was loaded from


class MapRegistry:
    def __init__(self, maps_dir: str | os.PathLike, root: str | os.PathLike | None = None,
                 poll_interval: float = 1.0,
                 on_load: Callable[[str, str, bool, str], None] | None = None):
        self.maps_dir = Path(maps_dir)
        self.root = Path(root) if root else self.maps_dir.resolve().parent
        self.poll_interval = poll_interval
        self.on_load = on_load
        self._scenes: dict[str, LoadedScene] = {}
        self._errors: dict[str, str] = {}
        self._failed_targets: dict[str, tuple[str, int]] = {}
        self._refresh_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.num_reloads = 0

    # ------------------------------------------------------------ reading
    def get(self, scene: str) -> LoadedScene | None:
        return self._scenes.get(scene)

    def snapshot(self) -> dict[str, LoadedScene]:
        return self._scenes

    def errors(self) -> dict[str, str]:
        return dict(self._errors)

    def published_scenes(self) -> list[str]:
        if not self.maps_dir.is_dir():
            return []
        return sorted(p.name for p in self.maps_dir.iterdir()
                      if not p.name.startswith(".") and ((p / CURRENT).is_symlink() or (p / PLAIN).is_file()))

    def known(self, scene: str) -> bool:
        return scene in self._scenes or scene in self._errors

    # ------------------------------------------------------------ loading
    def _target(self, scene: str) -> tuple[str, int] | None:
        link = self.maps_dir / scene / CURRENT
        try:
            if link.is_symlink():
                target = (link.parent / os.readlink(link)).resolve()
            else:
                target = (self.maps_dir / scene / PLAIN).resolve()
            return str(target), target.stat().st_mtime_ns
        except OSError:
            return None

    def refresh(self) -> list[str]:
        """Loads every scene whose `current` changed; returns the scenes switched."""
        switched = []
        with self._refresh_lock:
            for scene in self.published_scenes():
                target = self._target(scene)
                if target is None:
                    continue
                loaded = self._scenes.get(scene)
                if loaded is not None and loaded.target == target:
                    continue
                if self._failed_targets.get(scene) == target:
                    continue
                if self._load(scene, Path(target[0]), target):
                    switched.append(scene)
        return switched

    def _load(self, scene: str, path: Path, target: tuple[str, int]) -> bool:
        previous = self._scenes.get(scene)
        start = time.perf_counter()
        try:
            new_map = Map.open(path, root=self.root)
            new_map.top_down()  # computed now, not on the first page view
        except Exception as err:  # any failure keeps the previous version serving
            reason = f"{path.name}: {err}".splitlines()[0]
            self._errors[scene] = reason
            self._failed_targets[scene] = target
            LOGGER.error("scene %s: cannot load %s (kept %s): %s", scene, path, previous and previous.version, reason)
            if self.on_load:
                self.on_load(scene, path.stem, False, reason)
            return False
        seconds = time.perf_counter() - start
        if path.name == PLAIN:  # not a published version: name it by its time
            stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(target[1] / 1e9))
            new_map.version = f"{PLAIN}@{stamp}"
        entry = LoadedScene(scene, new_map, new_map.version, time.time(), seconds, target)
        self._scenes = {**self._scenes, scene: entry}  # one reference assignment: the switch
        self._errors.pop(scene, None)
        self._failed_targets.pop(scene, None)
        if previous is not None:
            self.num_reloads += 1
        LOGGER.info("scene %s: serving %s (%d points, loaded in %.2f s; previous %s)", scene, entry.version,
                    new_map.num_points, seconds, previous and previous.version)
        if self.on_load:
            self.on_load(scene, entry.version, True, "reload" if previous else "initial")
        return True

    # ------------------------------------------------------------ background
    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="map-reload", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.poll_interval):
            try:
                self.refresh()
            except Exception:  # never let the reload thread die
                LOGGER.exception("map refresh failed")

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None
