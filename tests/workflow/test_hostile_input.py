"""Issue #14, cases 5, 8 and 9: paths that a shell would split or run, names
that would corrupt a text output, and a map whose vocabulary cannot be checked.

The native stages are rerun (`--forcerun average_descriptors`) on a copy of the
tiny workflow's results, so no SfM is repeated."""

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from conftest import ROOT, tiny_config

# A name a shell would split (space), unquote (quotes) or run ($(), backticks).
HOSTILE = "a b 'q\" $(touch PWNED) `touch PWNED2`"


def hostile_checkout(parent: Path) -> Path:
    """The workflow's files under a folder whose name needs quoting; the plugin
    binaries are reached through it (a symlink to this checkout's plugins/)."""
    checkout = parent / f"check out {HOSTILE}"
    checkout.mkdir(parents=True)
    for name in ("Snakefile", "config.yaml"):
        shutil.copy2(ROOT / name, checkout / name)
    for name in ("workflow", "schemas"):
        shutil.copytree(ROOT / name, checkout / name, ignore=shutil.ignore_patterns("__pycache__"))
    (checkout / "plugins").symlink_to(ROOT / "plugins")
    return checkout


def test_hostile_checkout_workdir_and_vocabulary_path(tiny_workflow, tmp_path):
    checkout = hostile_checkout(tmp_path)
    workdir = tmp_path / f"work dir {HOSTILE}"
    workdir.mkdir()
    shutil.copytree(tiny_workflow / "results", workdir / "results", symlinks=True)
    vocabulary = workdir / f"v {HOSTILE}.h5"
    shutil.copy2(tiny_workflow / "results" / "_shared" / "vocabulary.h5", vocabulary)
    config = tiny_config(vocabulary={"path": str(vocabulary)})
    config_path = workdir / "config.yaml"
    config_path.write_text(yaml.safe_dump(config))
    result = subprocess.run(
        [sys.executable, "-m", "snakemake", "-s", str(checkout / "Snakefile"), "-d", str(workdir),
         "--configfile", str(config_path), "--cores", "2", "--forcerun", "average_descriptors",
         "results/tiny/poses.txt"],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert not list(tmp_path.rglob("PWNED*")), "a path was run as a command"
    assert "Finished jobid" in result.stderr + result.stdout
    for rule in ("average_descriptors", "assign_words", "compress", "localize"):
        assert (workdir / "logs" / rule / "tiny.log").is_file(), rule
    with h5py.File(workdir / "results" / "tiny" / "map.h5", "r") as f:
        recorded = f.attrs["vocabulary_path"]  # fixed-length string: bytes in h5py
        assert (recorded.decode() if isinstance(recorded, bytes) else recorded) == str(vocabulary)
    lines = [line for line in (workdir / "results" / "tiny" / "poses.txt").read_text().splitlines()
             if not line.startswith("#")]  # fmt: skip
    assert len(lines) >= 2


def test_sweep_commands_keep_hostile_paths_whole(tiny_workflow, tmp_path):
    """The sweep rules run the plugin command through sweep_variant.py: every
    argument of the printed shell command, split as the shell does, is whole."""
    checkout = hostile_checkout(tmp_path)
    workdir = tmp_path / f"work dir {HOSTILE}"
    workdir.mkdir()
    shutil.copytree(tiny_workflow / "results", workdir / "results", symlinks=True)
    vocabulary = workdir / f"v {HOSTILE}.h5"
    shutil.copy2(tiny_workflow / "results" / "_shared" / "vocabulary.h5", vocabulary)
    config = tiny_config(
        vocabulary={"path": str(vocabulary)},
        sweep={"methods": ["hybrid"], "budgets": [0.2], "budget_basis": "points", "references": False,
               "ablation_budget": None, "picture_budget": None},
    )  # fmt: skip
    config_path = workdir / "config.yaml"
    config_path.write_text(yaml.safe_dump(config))
    result = subprocess.run(
        [sys.executable, "-m", "snakemake", "-s", str(checkout / "Snakefile"), "-d", str(workdir),
         "--configfile", str(config_path), "--cores", "1", "--dry-run", "--printshellcmds", "--forceall",
         "results/tiny/sweep/hybrid/0.2/localize.json"],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    commands = [line.strip() for line in result.stdout.splitlines() if "sweep_variant.py" in line]
    assert len(commands) == 2, result.stdout
    for command in commands:
        argv = shlex.split(command)
        assert str(checkout / "workflow" / "scripts" / "sweep_variant.py") in argv, argv
        assert str(vocabulary) in argv
        assert (
            os.path.join(str(checkout), "plugins", "build", "bin", argv[argv.index("--") + 1].rsplit("/", 1)[-1])
            in argv
        )


PLUGIN_BIN = ROOT / "plugins" / "build" / "bin"


def localize(tiny: Path, map_path: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(PLUGIN_BIN / "localize"), "--map", str(map_path), "--queries", str(tiny / "queries.h5"),
         "--vocabulary", str(tiny.parent / "_shared" / "vocabulary.h5"), "--poses", str(out / "poses.txt"),
         "--csv", str(out / "localization.csv"), "--threads", "1"],
        capture_output=True, text=True,
    )  # fmt: skip


def test_map_without_vocabulary_checksum_is_refused(tiny_workflow, tmp_path):
    """Case 5: a map whose vocabulary_checksum is empty cannot be checked
    against the vocabulary given; localize fails naming the map."""
    tiny = tiny_workflow / "results" / "tiny"
    map_path = tmp_path / "map.h5"
    shutil.copy2(tiny / "map.h5", map_path)
    with h5py.File(map_path, "r+") as f:  # checksums: "scene=... vocabulary=fnv1a64:..."
        packed = f.attrs["checksums"].decode()
        emptied = " ".join("vocabulary=" if p.startswith("vocabulary=") else p for p in packed.split())
        f.attrs.modify("checksums", np.bytes_(emptied.ljust(len(packed))))
    result = localize(tiny, map_path, tmp_path)
    assert result.returncode != 0
    assert not (tmp_path / "poses.txt").exists()
    message = (result.stderr + result.stdout).strip().splitlines()[-1]
    assert f"map '{map_path}' records no vocabulary_checksum" in message


def test_make_unlock_removes_a_stale_lock(tmp_path):
    """Case 18: after a kill -9, Snakemake's lock stays; plain `snakemake
    --unlock` fails ("Workflow requires a total number of cores"), `make
    unlock` works."""
    workdir = tmp_path / "work"
    locks = workdir / ".snakemake" / "locks"
    locks.mkdir(parents=True)
    (locks / "0.input.lock").write_text(str(workdir / "results" / "tiny" / "scene.h5"))
    (locks / "0.output.lock").write_text(str(workdir / "results" / "tiny" / "map.h5"))
    config = workdir / "config.yaml"
    config.write_text(yaml.safe_dump(tiny_config()))
    venv = Path(sys.executable).parent.parent
    result = subprocess.run(
        ["make", "-C", str(ROOT), f"VENV={venv}", f"CONFIG={config}", f"SNAKEMAKE_ARGS=-d {workdir}", "unlock"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert not locks.exists() or list(locks.iterdir()) == []


@pytest.fixture
def full_disk(tmp_path):
    """A 64 KiB tmpfs (root only): a disk that fills up while a map is written."""
    mount_point = tmp_path / "small disk"
    mount_point.mkdir()
    if (
        os.geteuid() != 0
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount_point)], capture_output=True
        ).returncode
        != 0
    ):
        pytest.skip("needs root to mount a small tmpfs")
    try:
        yield mount_point
    finally:
        subprocess.run(["umount", str(mount_point)], check=True)


def test_compress_on_a_full_disk_says_so(tiny_workflow, full_disk):
    """Case 16: no "HDF5: slist already enabled?", but that writing the map
    failed for lack of space, naming the file; no partial map is left."""
    tiny = tiny_workflow / "results" / "tiny"
    output = full_disk / "map.h5"
    result = subprocess.run(
        [str(PLUGIN_BIN / "compress"), "--scene", str(tiny / "scene.h5"), "--descriptors", str(tiny / "descriptors.h5"),
         "--words", str(tiny / "words.h5"), "--vocabulary", str(tiny.parent / "_shared" / "vocabulary.h5"), "--output", str(output),
         "--compression.budget=0.9"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode != 0
    message = result.stderr.strip().splitlines()[-1]
    assert "writing failed for lack of space" in message and str(output) in message, message
    assert "slist" not in message
    assert list(full_disk.iterdir()) == []


def renamed_queries(tiny: Path, out: Path, first_name: str) -> Path:
    path = out / "queries.h5"
    shutil.copy2(tiny / "queries.h5", path)
    with h5py.File(path, "r+") as f:
        names = [n.decode() if isinstance(n, bytes) else n for n in f["queries/name"][()]]
        names[0] = first_name
        del f["queries/name"]
        f.create_dataset("queries/name", data=names, dtype=h5py.string_dtype())
    return path


def test_query_name_with_a_space_survives_poses_txt(tiny_workflow, tmp_path):
    """Case 9: `query 000.jpg` is written whole by the native poses.txt writer
    and read back whole (name first, the 7 numbers last)."""
    from text_formats import read_poses

    tiny = tiny_workflow / "results" / "tiny"
    queries = renamed_queries(tiny, tmp_path, "query 000.jpg")
    result = subprocess.run(
        [str(PLUGIN_BIN / "localize"), "--map", str(tiny / "map.h5"), "--queries", str(queries),
         "--vocabulary", str(tiny.parent / "_shared" / "vocabulary.h5"), "--poses", str(tmp_path / "poses.txt"),
         "--csv", str(tmp_path / "localization.csv"), "--threads", "1"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "query 000.jpg" in read_poses(tmp_path / "poses.txt")


def test_query_name_with_a_newline_cannot_inject_a_line(tiny_workflow, tmp_path):
    tiny = tiny_workflow / "results" / "tiny"
    queries = renamed_queries(tiny, tmp_path, "q.jpg 1 0 0 0 0 0 0\nfake.jpg")
    result = subprocess.run(
        [str(PLUGIN_BIN / "localize"), "--map", str(tiny / "map.h5"), "--queries", str(queries),
         "--vocabulary", str(tiny.parent / "_shared" / "vocabulary.h5"), "--poses", str(tmp_path / "poses.txt"),
         "--csv", str(tmp_path / "localization.csv"), "--threads", "1"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert not (tmp_path / "poses.txt").exists() or "fake.jpg" not in (tmp_path / "poses.txt").read_text()
    if result.returncode != 0:
        assert "control character" in result.stderr.strip().splitlines()[-1]


def test_photo_names_with_control_characters_are_refused_at_input(tmp_path):
    """Case 9 at input: a photo whose file name holds a newline fails its scene
    in one line naming the scene, the file and the cause."""
    from extract_query_features import query_images
    from stage_io import StageError

    folder = tmp_path / "queries"
    folder.mkdir()
    (folder / "good one.jpg").write_bytes(b"x")
    (folder / "bad\nname.jpg").write_bytes(b"x")
    with pytest.raises(StageError) as err:
        query_images("s", folder, None)
    message = str(err.value)
    assert message.startswith("scene s: ") and "U+000A" in message and "\n" not in message
    from run_sfm import check_image_folder

    with pytest.raises(StageError, match="scene s: .*control character U\\+000A"):
        check_image_folder("s", folder)
    (folder / "bad\nname.jpg").unlink()
    assert query_images("s", folder, None)[1] == ["good one.jpg"]
