"""Fixtures of the service tests: the tiny scene's map published under maps/,
and one server on it (helpers in serving.py)."""

from pathlib import Path

import pytest

from serving import publish, running_server


@pytest.fixture(scope="session")
def tiny_results(tiny_workflow) -> Path:
    return tiny_workflow / "results" / "tiny"


@pytest.fixture(scope="session")
def published(tiny_workflow, tmp_path_factory) -> Path:
    """A working directory whose maps/tiny/current is the tiny scene's map
    (its vocabulary found through the map's vocabulary_path, relative to the
    workflow's working directory recorded in the sidecar)."""
    root = tmp_path_factory.mktemp("serve")
    publish(root, "tiny", tiny_workflow / "results" / "tiny" / "map.h5")
    return root


@pytest.fixture(scope="session")
def server(published, tmp_path_factory):
    log = tmp_path_factory.mktemp("server-log") / "server.log"
    with running_server(published / "maps", "--max-upload-mb", "1", "--max-pixels", "200000", log=log) as url:
        yield url
