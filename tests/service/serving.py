"""Helpers and fixtures of the service tests: publishing as ops/publish_map.py
does, `hybridmap serve` started on 127.0.0.1 (a free port) as a subprocess and
stopped at the end, everything bounded in time. (Not a conftest.py: the
workflow tests import the top-level tests/conftest.py by that name.) Test
modules import the fixtures they use from here."""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import h5py
import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
STARTUP_SECONDS = 120


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def publish(root: Path, scene: str, map_path: Path, force: bool = False) -> str:
    """Publishes `map_path` ({workdir}/results/{scene}/map.h5) under root/maps
    as the nightly rebuild does, with the vocabulary its vocabulary_path names
    in that working directory; returns the version."""
    from publish_map import PublishOptions, _text_attribute, publish as publish_map

    with h5py.File(map_path, "r") as f:
        vocabulary = Path(map_path).parents[2] / _text_attribute(f, "vocabulary_path")
    result = publish_map(
        scene, map_path, None, PublishOptions.from_config({}), root=root, force=force, vocabulary_path=vocabulary
    )
    assert result.published, result.reason
    return result.current


@contextlib.contextmanager
def running_server(maps: Path, *args: str, log: Path):
    port = free_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "python"), os.environ.get("PYTHONPATH", "")])}
    with open(log, "w") as handle:
        process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "hybridmap",
                "serve",
                "--maps",
                str(maps),
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--workers",
                "2",
                "--poll-interval",
                "0.2",
                *args,
            ],
            stdout=handle,
            stderr=subprocess.STDOUT,
            env=env,
            cwd=maps.parent,
        )
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + STARTUP_SECONDS
        while True:
            if process.poll() is not None:
                pytest.fail(f"server exited ({process.returncode}):\n{log.read_text()[-3000:]}")
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(f"{url}/healthz", timeout=2).status_code == 200:
                    break
            if time.monotonic() > deadline:
                pytest.fail(f"server not healthy after {STARTUP_SECONDS} s:\n{log.read_text()[-3000:]}")
            time.sleep(0.2)
        yield url
    finally:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10)


@pytest.fixture(scope="session")
def tiny_results(tiny_workflow) -> Path:
    return tiny_workflow / "results" / "tiny"


@pytest.fixture(scope="session")
def published(tiny_workflow, tmp_path_factory) -> Path:
    """A working directory whose maps/tiny/current is the tiny scene's map,
    published with its vocabulary ({version}.vocabulary.h5)."""
    root = tmp_path_factory.mktemp("serve")
    publish(root, "tiny", tiny_workflow / "results" / "tiny" / "map.h5")
    return root


@pytest.fixture(scope="session")
def server(published, tmp_path_factory):
    log = tmp_path_factory.mktemp("server-log") / "server.log"
    with running_server(published / "maps", "--max-upload-mb", "1", "--max-pixels", "200000", log=log) as url:
        yield url
