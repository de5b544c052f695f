"""Publishing of maps (ops/publish_map.py) on small fake map
files and fake eval.json: versioning, the atomic switch, retention, refusal
of a worse map, corrupt detection."""

import datetime
import json
import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest

import publish_map
from config_defaults import block_defaults
from publish_map import PublishOptions, publish, rollback, verify
from map_stub import stub_content, write_stub_map
from stage_io import StageError

SCRIPT = Path(publish_map.__file__)
VERSION_RE = re.compile(r"^\d{8}T\d{6}Z-[0-9a-f]{12}$")
T0 = datetime.datetime(2026, 12, 13, 3, 15, tzinfo=datetime.timezone.utc)


def at(minutes: int) -> datetime.datetime:
    return T0 + datetime.timedelta(minutes=minutes)


def fake_map(path: Path, content: bytes) -> Path:
    """A valid (empty) map.h5 told apart by `content` (map_stub.stub_content)."""
    return write_stub_map(path, content)


def fake_eval(path: Path, registered: float, recall: dict[str, float] | None = None) -> Path:
    path.write_text(json.dumps({"registered_fraction": registered, "recall": recall or {"0.25m_2deg": registered}}))
    return path


def options(**overrides) -> PublishOptions:
    return PublishOptions.from_config(overrides)


def current_target(root: Path, scene: str = "s") -> str:
    return os.readlink(root / "maps" / scene / "current")


def test_defaults_come_from_the_schema():
    expected = {"dir": "maps", "keep": 5, "max_registration_drop": 0.05, "max_recall_drop": 0.05}
    assert block_defaults("publish") == expected
    assert options() == PublishOptions("maps", 5, 0.05, 0.05)
    with pytest.raises(ValueError, match="publish.keep"):
        options(keep=0)
    with pytest.raises(ValueError, match="unknown keys"):
        options(kepe=3)


def test_publish_creates_version_sidecar_and_current(tmp_path):
    source = fake_map(tmp_path / "results/s/map.h5", b"map one")
    evaluation = fake_eval(tmp_path / "results/s/eval.json", 0.9)
    result = publish("s", source, evaluation, options(), root=tmp_path, now=T0)

    assert result.published and VERSION_RE.match(result.current)
    assert result.current.startswith("20261213T031500Z-")
    directory = tmp_path / "maps" / "s"
    checksum = publish_map.sha256_of(source)
    assert result.current.endswith(checksum[:12])
    assert stub_content(directory / f"{result.current}.h5") == b"map one"
    # A relative symlink: the folder can be moved or served from elsewhere.
    assert current_target(tmp_path) == f"{result.current}.h5"
    assert stub_content(directory / "current") == b"map one"
    sidecar = json.loads((directory / f"{result.current}.json").read_text())
    assert sidecar["sha256"] == checksum
    assert sidecar["source"] == str(source.resolve())
    assert sidecar["size_bytes"] == source.stat().st_size
    assert sidecar["eval"] == {"registered_fraction": 0.9, "recall": {"0.25m_2deg": 0.9}}
    assert sidecar["previous"] is None
    assert verify(tmp_path / "maps") == []
    assert not list(directory.glob(".*.tmp"))


def test_same_map_publishes_no_new_version(tmp_path):
    source = fake_map(tmp_path / "map.h5", b"same")
    first = publish("s", source, None, options(), root=tmp_path, now=at(0))
    again = publish("s", source, None, options(), root=tmp_path, now=at(1))
    assert not again.published and again.reason.startswith("unchanged")
    assert again.current == first.current
    assert publish_map.list_versions(tmp_path / "maps" / "s") == [first.current]


def test_switch_is_atomic_for_readers(tmp_path):
    """A reader opening `current` while maps are published sees a whole map,
    old or new, never a missing or partial file."""
    contents = [bytes([i + 1]) * 256 for i in range(12)]
    whole = {write_stub_map(tmp_path / f"expected{i}.h5", c).read_bytes() for i, c in enumerate(contents)}
    source = tmp_path / "map.h5"
    fake_map(source, contents[0])
    publish("s", source, None, options(keep=3), root=tmp_path, now=at(0))
    current = tmp_path / "maps" / "s" / "current"
    seen, errors, done = set(), [], threading.Event()

    def reader():
        while not done.is_set():
            try:
                data = current.read_bytes()
            except OSError as err:  # a missing link or a pruned target
                errors.append(err)
                continue
            if data not in whole:
                errors.append(ValueError(f"partial map of {len(data)} bytes"))
            seen.add(data[:1])

    thread = threading.Thread(target=reader)
    thread.start()
    try:
        for i, content in enumerate(contents[1:], start=1):
            fake_map(source, content)
            assert publish("s", source, None, options(keep=3), root=tmp_path, now=at(i)).published
    finally:
        done.set()
        thread.join()
    assert errors == []
    assert stub_content(current) == contents[-1]


def test_failed_switch_keeps_the_old_current(tmp_path, monkeypatch):
    source = fake_map(tmp_path / "map.h5", b"old")
    old = publish("s", source, None, options(), root=tmp_path, now=at(0)).current
    fake_map(source, b"new")
    real_replace = os.replace

    def failing_replace(src, dst):
        if Path(dst).name == "current":
            raise OSError("disk full")
        return real_replace(src, dst)

    monkeypatch.setattr(publish_map.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        publish("s", source, None, options(), root=tmp_path, now=at(1))
    monkeypatch.undo()
    assert current_target(tmp_path) == f"{old}.h5"
    assert stub_content(tmp_path / "maps" / "s" / "current") == b"old"
    # The next publish cleans up and switches.
    assert publish("s", source, None, options(), root=tmp_path, now=at(2)).published
    assert stub_content(tmp_path / "maps" / "s" / "current") == b"new"
    assert not list((tmp_path / "maps" / "s").glob(".*.tmp"))


def test_retention_keeps_the_last_n_versions(tmp_path):
    source = tmp_path / "map.h5"
    versions = []
    for i in range(5):
        fake_map(source, f"map {i}".encode())
        versions.append(publish("s", source, None, options(keep=3), root=tmp_path, now=at(i)).current)
    directory = tmp_path / "maps" / "s"
    assert publish_map.list_versions(directory) == versions[-3:]
    assert sorted(p.name for p in directory.glob("*.h5")) == sorted(f"{v}.h5" for v in versions[-3:])
    assert current_target(tmp_path) == f"{versions[-1]}.h5"
    assert json.loads((directory / f"{versions[-1]}.json").read_text())["previous"] == versions[-2]


@pytest.mark.parametrize(
    "registered, recall, accepted",
    [
        (0.86, {"0.25m_2deg": 0.80}, True),  # within both margins
        (0.95, {"0.25m_2deg": 0.90}, True),  # better
        (0.80, {"0.25m_2deg": 0.80}, False),  # registration drop 0.10 > 0.05
        (0.90, {"0.25m_2deg": 0.70}, False),  # recall drop 0.10 > 0.05
        (0.90, {}, False),  # a threshold the published map has is missing
    ],
)
def test_worse_map_never_replaces_current(tmp_path, registered, recall, accepted):
    source = fake_map(tmp_path / "map.h5", b"good")
    evaluation = fake_eval(tmp_path / "eval.json", 0.9, {"0.25m_2deg": 0.8})
    good = publish("s", source, evaluation, options(), root=tmp_path, now=at(0)).current
    fake_map(source, b"candidate")
    evaluation.write_text(json.dumps({"registered_fraction": registered, "recall": recall}))
    result = publish("s", source, evaluation, options(), root=tmp_path, now=at(1))
    assert result.published is accepted
    if accepted:
        assert current_target(tmp_path) != f"{good}.h5"
    else:
        assert result.reason.startswith("refused")
        assert result.current == good
        assert current_target(tmp_path) == f"{good}.h5"
        assert publish_map.list_versions(tmp_path / "maps" / "s") == [good]


def test_margins_are_configurable_and_force_overrides(tmp_path):
    source = fake_map(tmp_path / "map.h5", b"good")
    evaluation = fake_eval(tmp_path / "eval.json", 0.9)
    publish("s", source, evaluation, options(), root=tmp_path, now=at(0))
    fake_map(source, b"worse")
    fake_eval(evaluation, 0.75)
    assert not publish("s", source, evaluation, options(), root=tmp_path, now=at(1)).published
    loose = options(max_registration_drop=0.2, max_recall_drop=0.2)
    assert publish("s", source, evaluation, loose, root=tmp_path, now=at(2)).published
    fake_map(source, b"much worse")
    fake_eval(evaluation, 0.1)
    assert publish("s", source, evaluation, options(), root=tmp_path, force=True, now=at(3)).published


def test_missing_eval_is_refused_once_figures_were_published(tmp_path):
    source = fake_map(tmp_path / "map.h5", b"good")
    publish("s", source, fake_eval(tmp_path / "eval.json", 0.9), options(), root=tmp_path, now=at(0))
    fake_map(source, b"no eval")
    result = publish("s", source, tmp_path / "absent.json", options(), root=tmp_path, now=at(1))
    assert not result.published and "no eval.json" in result.reason


def test_bad_inputs_raise(tmp_path):
    with pytest.raises(StageError, match="no map to publish"):
        publish("s", tmp_path / "absent.h5", None, options(), root=tmp_path)
    source = fake_map(tmp_path / "map.h5", b"m")
    bad = tmp_path / "eval.json"
    bad.write_text('{"registered_fraction": 1.5}')
    os.utime(bad, (source.stat().st_mtime + 1,) * 2)
    with pytest.raises(StageError, match="registered_fraction"):
        publish("s", source, bad, options(), root=tmp_path)
    fake_eval(bad, 0.5)
    os.utime(bad, (source.stat().st_mtime - 10,) * 2)
    with pytest.raises(StageError, match="stale evaluation"):
        publish("s", source, bad, options(), root=tmp_path)
    assert not (tmp_path / "maps" / "s" / "current").exists()


def test_corrupt_published_map_is_detected_and_replaced(tmp_path):
    source = fake_map(tmp_path / "map.h5", b"published map")
    evaluation = fake_eval(tmp_path / "eval.json", 0.9)
    version = publish("s", source, evaluation, options(), root=tmp_path, now=at(0)).current
    published = tmp_path / "maps" / "s" / f"{version}.h5"
    published.write_bytes(b"published mAp")  # bit rot: same size, other bytes

    problems = verify(tmp_path / "maps")
    assert len(problems) == 1 and problems[0].version == version
    assert "checksum mismatch (CURRENT)" in problems[0].message
    cli = subprocess.run(
        [sys.executable, str(SCRIPT), "--root", str(tmp_path), "verify"], capture_output=True, text=True
    )
    assert cli.returncode == 1 and f"CORRUPT s {version}" in cli.stdout

    # A corrupt current map is replaced even by a map that evaluates worse.
    fake_map(source, b"rebuilt map")
    fake_eval(evaluation, 0.5)
    assert publish("s", source, evaluation, options(), root=tmp_path, now=at(1)).published
    (tmp_path / "maps" / "s" / f"{version}.h5").unlink()
    (tmp_path / "maps" / "s" / f"{version}.json").unlink()
    assert verify(tmp_path / "maps") == []


def test_verify_reports_a_dangling_current(tmp_path):
    source = fake_map(tmp_path / "map.h5", b"m")
    version = publish("s", source, None, options(), root=tmp_path, now=at(0)).current
    (tmp_path / "maps" / "s" / f"{version}.h5").unlink()
    messages = [p.message for p in verify(tmp_path / "maps")]
    assert any("points at a missing version" in m for m in messages)
    assert any("is missing" in m for m in messages)


def test_cli_publish_list_verify(tmp_path):
    source = fake_map(tmp_path / "results/s/map.h5", b"cli map")
    evaluation = fake_eval(tmp_path / "results/s/eval.json", 0.7)
    config = tmp_path / "config.yaml"
    config.write_text("scenes: {s: {images: x}}\npublish: {dir: published, keep: 2}\n")

    def cli(*args):
        return subprocess.run(
            [sys.executable, str(SCRIPT), "--config", str(config), "--root", str(tmp_path), *args],
            capture_output=True, text=True,
        )  # fmt: skip

    run = cli("publish", "--scene", "s", "--map", str(source), "--eval", str(evaluation))
    assert run.returncode == 0, run.stderr
    assert stub_content(tmp_path / "published" / "s" / "current") == b"cli map"
    fake_map(source, b"worse cli map")
    fake_eval(evaluation, 0.1)
    refused = cli("publish", "--scene", "s", "--map", str(source), "--eval", str(evaluation))
    assert refused.returncode == 3 and "refused" in refused.stdout
    listing = cli("list")
    assert listing.returncode == 0 and listing.stdout.startswith("* s ") and "registered 0.700" in listing.stdout
    assert cli("verify").returncode == 0


def test_rollback_to_the_previous_version(tmp_path):
    source = tmp_path / "map.h5"
    versions = []
    for i in range(3):
        fake_map(source, f"map {i}".encode())
        versions.append(publish("s", source, None, options(), root=tmp_path, now=at(i)).current)
    assert rollback(tmp_path / "maps", "s") == versions[1]
    assert current_target(tmp_path) == f"{versions[1]}.h5"
    assert rollback(tmp_path / "maps", "s", versions[2]) == versions[2]
    (tmp_path / "maps" / "s" / f"{versions[0]}.h5").write_bytes(b"rotten")
    with pytest.raises(StageError, match="corrupt"):
        rollback(tmp_path / "maps", "s", versions[0])
    assert current_target(tmp_path) == f"{versions[2]}.h5"


@pytest.mark.parametrize("kind", ["text", "scene.h5", "truncated", "no vocabulary checksum", "format_version 99"])
def test_publish_refuses_what_is_not_a_map(tmp_path, kind):
    """Issue #14 case 11: a candidate is opened and validated as a map
    (layout, format_version, checksums, vocabulary id) before it can become
    current; `verify` stays clean and `current` is untouched."""
    good = fake_map(tmp_path / "good.h5", b"good")
    first = publish("s", good, None, options(), root=tmp_path, now=at(0)).current
    candidate = tmp_path / "candidate.h5"
    if kind == "text":
        candidate.write_text("not a map\n")
    elif kind == "scene.h5":
        import h5py

        with h5py.File(candidate, "w") as f:
            f.attrs["format_version"] = 1
            f.create_dataset("points/xyz", data=[[0.0, 0.0, 0.0]])
    elif kind == "truncated":
        data = fake_map(tmp_path / "whole.h5", b"whole").read_bytes()
        candidate.write_bytes(data[: len(data) // 2])
    else:
        import h5py

        fake_map(candidate, b"bad attrs")
        with h5py.File(candidate, "r+") as f:
            if kind == "no vocabulary checksum":
                f.attrs["checksums"] = "scene=fnv1a64:0123456789abcdef vocabulary="
            else:
                f.attrs["format_version"] = 99
    with pytest.raises(StageError, match=rf"scene s: not a valid map, not published: {re.escape(str(candidate))}"):
        publish("s", candidate, None, options(), root=tmp_path, now=at(1))
    assert current_target(tmp_path) == f"{first}.h5"
    cli = subprocess.run(
        [sys.executable, str(SCRIPT), "--root", str(tmp_path), "publish", "--scene", "s", "--map", str(candidate)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert cli.returncode == 1 and "Traceback" not in cli.stderr
    assert len([line for line in cli.stderr.splitlines() if line.strip()]) == 1, cli.stderr
    assert verify(tmp_path / "maps") == []


def test_map_problem_accepts_the_formats_localization_reads(tmp_path):
    """format_version 4 (positions on a uint16 grid or float32), 3 and 2
    (float64 poses and a camera table), which localization still reads; a
    version-3 file with version 2's image table is refused, naming the
    dataset, and so are grid positions without a valid position_grid."""
    import h5py
    import numpy as np

    for version in (2, 3, 4):
        assert publish_map.map_problem(write_stub_map(tmp_path / f"v{version}.h5", b"x", version)) is None
    mixed = write_stub_map(tmp_path / "mixed.h5", b"x", 2)
    with h5py.File(mixed, "r+") as f:
        f.attrs["format_version"] = 3
    assert "dataset images/qvec has dtype float64" in publish_map.map_problem(mixed)

    grid = write_stub_map(tmp_path / "grid.h5", b"x", 4)
    with h5py.File(grid, "r+") as f:
        for name in ("full/xyz", "compressed/xyz"):
            del f[name]
            f.create_dataset(name, data=np.zeros((0, 3), np.uint16))
    assert "dataset full/xyz has dtype uint16" in publish_map.map_problem(grid)  # no position_grid
    for text, problem in [("origin=0,0,0 step=0.5,0.5,0.5", None), ("origin=0,0 step=1,1,1", "position_grid")]:
        with h5py.File(grid, "r+") as f:
            f.attrs["position_grid"] = text
        found = publish_map.map_problem(grid)
        assert found is None if problem is None else problem in found, found


@pytest.mark.parametrize("damage", ["{not json", "[]", ""])
def test_corrupt_current_sidecar_blocks_publishing_and_every_subcommand_says_so(tmp_path, damage):
    """Issue #14 case 12: a current version whose sidecar is unreadable is not
    silently replaced by a worse map; publish, list, verify and rollback each
    report it in one line, without a traceback."""
    source = fake_map(tmp_path / "map.h5", b"good map")
    evaluation = fake_eval(tmp_path / "eval.json", 1.0)
    first = publish("s", source, evaluation, options(), root=tmp_path, now=at(0)).current
    second = publish("s", fake_map(source, b"good map 2"), fake_eval(evaluation, 1.0), options(), root=tmp_path,
                     now=at(1)).current  # fmt: skip
    (tmp_path / "maps" / "s" / f"{second}.json").write_text(damage)
    fake_map(source, b"much worse map")
    fake_eval(evaluation, 0.3)
    with pytest.raises(StageError, match=f"current version {second} is not verifiable"):
        publish("s", source, evaluation, options(), root=tmp_path, now=at(2))
    assert current_target(tmp_path) == f"{second}.h5"

    def cli(*args):
        return subprocess.run([sys.executable, str(SCRIPT), "--root", str(tmp_path), *args], capture_output=True,
                              text=True)  # fmt: skip

    runs = {
        "publish": cli("publish", "--scene", "s", "--map", str(source), "--eval", str(evaluation)),
        "list": cli("list"),
        "verify": cli("verify"),
    }
    for name, run in runs.items():
        output = run.stdout + run.stderr
        assert "Traceback" not in output, (name, output)
        assert run.returncode != 0, (name, output)
        lines = [line for line in output.splitlines() if f"{second}" in line and "unreadable sidecar" in line]
        assert len(lines) == 1, (name, output)
    assert current_target(tmp_path) == f"{second}.h5"
    # Resolving it: rollback to the last verifiable version, then publishing compares against it.
    assert rollback(tmp_path / "maps", "s", first) == first
    assert publish("s", source, evaluation, options(), root=tmp_path, now=at(3)).reason.startswith("refused")


def map_with_vocabulary(root: Path, content: bytes, vocabulary_id: str = "stub") -> tuple[Path, Path]:
    """A stub map naming results/_shared/vocabulary.h5 (relative to `root`, as
    the workflow writes it) and that vocabulary, told apart by `content`."""
    import h5py

    source = fake_map(root / "results/s/map.h5", content)
    with h5py.File(source, "a") as f:
        f.attrs["vocabulary_path"] = "results/_shared/vocabulary.h5"
    vocabulary = root / "results/_shared/vocabulary.h5"
    vocabulary.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(vocabulary, "w") as f:
        f.attrs["vocabulary_id"] = vocabulary_id
        f.create_dataset("words", data=list(content))
    return source, vocabulary


def test_each_version_carries_its_vocabulary(tmp_path):
    """The service loads `{version}.vocabulary.h5` beside the map: a version
    stays usable after the workflow retrains its vocabulary, rollback brings
    back the vocabulary of its map, pruning and verify cover it."""
    directory = tmp_path / "maps" / "s"
    versions = []
    for i in range(4):
        source, vocabulary = map_with_vocabulary(tmp_path, f"map {i}".encode())
        versions.append(publish("s", source, None, options(keep=2), root=tmp_path, now=at(i)).current)
        copy = directory / f"{versions[-1]}.vocabulary.h5"
        assert copy.read_bytes() == vocabulary.read_bytes()
        sidecar = json.loads((directory / f"{versions[-1]}.json").read_text())
        assert sidecar["vocabulary"]["sha256"] == publish_map.sha256_of(vocabulary)
        assert sidecar["vocabulary"]["source"] == str(vocabulary.resolve())
    assert sorted(p.name for p in directory.glob("*.h5")) == sorted(
        name for v in versions[-2:] for name in (f"{v}.h5", f"{v}.vocabulary.h5")
    )
    assert verify(tmp_path / "maps") == []

    # A damaged vocabulary is a damaged version: verify names it, rollback refuses it.
    (directory / f"{versions[-2]}.vocabulary.h5").write_bytes(b"rotten")
    problems = verify(tmp_path / "maps")
    assert [p.version for p in problems] == [versions[-2]]
    assert "vocabulary.h5: checksum mismatch" in problems[0].message
    with pytest.raises(StageError, match="missing or corrupt.*vocabulary.h5"):
        rollback(tmp_path / "maps", "s")
    assert current_target(tmp_path) == f"{versions[-1]}.h5"

    # An orphan vocabulary (publish killed before its sidecar) is pruned.
    orphan = directory / "20261213T040000Z-000000000000.vocabulary.h5"
    orphan.write_bytes(b"orphan")
    source, _ = map_with_vocabulary(tmp_path, b"map 5")
    publish("s", source, None, options(keep=2), root=tmp_path, now=at(5))
    assert not orphan.exists()


def test_a_map_whose_vocabulary_is_missing_or_another_is_refused(tmp_path):
    source, vocabulary = map_with_vocabulary(tmp_path, b"map")
    vocabulary.unlink()
    with pytest.raises(StageError, match=r"scene s: vocabulary .*vocabulary.h5 of map .* not found"):
        publish("s", source, None, options(), root=tmp_path, now=at(0))
    source, vocabulary = map_with_vocabulary(tmp_path, b"map", vocabulary_id="other")
    with pytest.raises(StageError, match="vocabulary_id 'other', but map .* was built with 'stub'"):
        publish("s", source, None, options(), root=tmp_path, now=at(0))
    assert not (tmp_path / "maps" / "s").exists() or not list((tmp_path / "maps" / "s").glob("*.h5"))
    # --vocabulary overrides the attribute (the default one is the other id here).
    _, moved = map_with_vocabulary(tmp_path / "elsewhere", b"map")
    cli = subprocess.run(
        [sys.executable, str(SCRIPT), "--root", str(tmp_path), "publish", "--scene", "s", "--map", str(source),
         "--vocabulary", str(moved)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert cli.returncode == 0, cli.stderr
    version = current_target(tmp_path)[: -len(".h5")]
    assert (tmp_path / "maps" / "s" / f"{version}.vocabulary.h5").read_bytes() == moved.read_bytes()
