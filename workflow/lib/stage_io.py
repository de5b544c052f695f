"""Plumbing shared by the Python stages: logging and atomic outputs."""

import contextlib
import logging
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Iterator

LOGGER_NAME = "hybridmap"


class StageError(RuntimeError):
    """Bad input or a failed stage; the message names the scene and the file."""


def setup_logging(
    log_path: str | os.PathLike | None = None, verbose: bool = False, capture_native: bool = False
) -> logging.Logger:
    """Log to stderr, and to `log_path` when given (Snakemake's `log:`).

    With `capture_native`, file descriptor 2 itself is redirected to the log,
    so that what native libraries (COLMAP's glog, HDF5) print lands there too.
    """
    logger = logging.getLogger(LOGGER_NAME)
    logger.handlers.clear()
    logger.setLevel(logging.DEBUG if verbose else logging.INFO)
    formatter = logging.Formatter("%(asctime)s %(levelname)s %(message)s", "%H:%M:%S")
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if log_path:
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
        if capture_native:
            sys.stderr.flush()
            log_fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(log_fd, 2)
            os.close(log_fd)
            _send_colmap_log_to_stderr()
        else:
            handlers.append(logging.FileHandler(log_path, mode="w"))
    for handler in handlers:
        handler.setFormatter(formatter)
        logger.addHandler(handler)
    logger.propagate = False
    return logger


def _send_colmap_log_to_stderr() -> None:
    try:
        import pycolmap
    except ImportError:
        return
    pycolmap.logging.logtostderr = True
    pycolmap.logging.minloglevel = 0


def get_logger() -> logging.Logger:
    return logging.getLogger(LOGGER_NAME)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, is_dir: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling of `path`; rename it to `path` on success.

    On any exception the temporary file or folder is removed and `path` is
    left as it was, so an interrupted stage never leaves a half-written output
    that a later run would trust.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if is_dir:
        tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    else:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        tmp = Path(name)
    try:
        yield tmp
        # mkstemp/mkdtemp create private files; outputs get the usual mode.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, (0o777 if is_dir else 0o666) & ~umask)
        if is_dir and path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
        raise


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Removes what an interrupted (killed) run of atomic_output(path) left
    behind: `.{name}.*.tmp` files or folders and their SQLite `-wal`, `-shm`
    and `-journal` companions. Call it at the start of the stage that owns
    `path` (Snakemake runs one job per output at a time); returns what it removed."""
    path = Path(path)
    removed = []
    if not path.parent.is_dir():
        return removed
    for stale in sorted(path.parent.glob(f".{glob_escape(path.name)}.*.tmp*")):
        if not stale.name.endswith((".tmp", ".tmp-wal", ".tmp-shm", ".tmp-journal")):
            continue
        if stale.is_dir() and not stale.is_symlink():
            shutil.rmtree(stale, ignore_errors=True)
        else:
            stale.unlink(missing_ok=True)
        removed.append(stale)
    return removed


def glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def run_stage(function, *args, **kwargs):
    """Run a stage from a CLI or Snakemake entry: a StageError becomes a
    one-line message and exit code 1 instead of a traceback."""
    logger = get_logger()
    try:
        return function(*args, **kwargs)
    except StageError as err:
        logger.error("%s", err)
        sys.exit(1)
