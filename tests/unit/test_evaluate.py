"""evaluate.py on small fake inputs: unregistered queries are failures in
recall and are left out of the error percentiles; map bytes come from the
map's attributes. Also the failure-tolerant sweep steps (sweep_variant.py)."""

import json
import sys

import h5py
import numpy as np
import pytest

from evaluate import evaluate, main as evaluate_main
from h5layout import write_strings
from sweep_variant import evaluate_variant, map_basis_budget, run_step, with_points_basis
from text_formats import Pose, write_poses

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
CSV_HEADER = (
    "name,registered,features,unique_matches,multi_matches,inliers,ransac_iterations,"
    "ms_words,ms_matching,ms_ransac,ms_refinement,ms_total,focal_px,error\n"
)
MAP_ATTRS = {
    "method": "hybrid",
    "budget": 0.03,
    "full_bytes": 6000,
    "compressed_bytes": 2000,
    "fixed_bytes": 22064,
    "bytes_used": 30064,
    "vocabulary_bytes": 512000,
    "uncompressed_bytes": 1002064,
    "num_full_points": 30,
    "num_compressed_points": 70,
}


def pose_at(centre) -> Pose:
    # identity rotation: tvec = -centre
    return Pose(IDENTITY.copy(), -np.asarray(centre, dtype=float))


@pytest.fixture
def fake_run(tmp_path):
    """Four queries: q0 exact, q1 0.3 m off, q2 and q3 not registered."""
    names = ["q0.jpg", "q1.jpg", "q2.jpg", "q3.jpg"]
    with h5py.File(tmp_path / "queries.h5", "w") as f:
        f.attrs["format_version"] = 1
        write_strings(f.create_group("queries"), "name", names)
    truth = {name: pose_at([i, 0.0, 0.0]) for i, name in enumerate(names)}
    write_poses(tmp_path / "gt.txt", truth)
    write_poses(tmp_path / "poses.txt", {"q0.jpg": pose_at([0, 0, 0]), "q1.jpg": pose_at([1.0, 0.3, 0.0])})
    rows = [
        f"{n},{int(i < 2)},100,20,0,{15 if i < 2 else 0},50,1,2,3,4,{10.0 * (i + 1)},1000,\n"
        for i, n in enumerate(names)
    ]
    (tmp_path / "localization.csv").write_text(CSV_HEADER + "".join(rows))
    with h5py.File(tmp_path / "map.h5", "w") as f:
        for key, value in MAP_ATTRS.items():
            f.attrs[key] = value
    return tmp_path


def run_evaluate(d, thresholds=((0.25, 2), (0.5, 5))):
    return evaluate(
        "fake",
        d / "poses.txt",
        d / "gt.txt",
        d / "queries.h5",
        d / "localization.csv",
        d / "map.h5",
        [list(t) for t in thresholds],
    )


def test_unregistered_queries_fail_every_threshold(fake_run):
    result = run_evaluate(fake_run)
    assert result["queries"] == 4
    assert result["registered"] == 2
    assert result["registered_fraction"] == 0.5
    # 0.25 m: only q0 (q1 is 0.3 m off); 0.5 m: q0 and q1; q2, q3 never count.
    assert result["recall"] == {"0.25m_2deg": 0.25, "0.5m_5deg": 0.5}
    # percentiles over the registered queries only: median of {0, 0.3}
    assert result["position_error"]["p50"] == pytest.approx(0.15)
    assert result["rotation_error_deg"]["p50"] == pytest.approx(0.0, abs=1e-6)
    per_query = {q["name"]: q for q in result["per_query"]}
    assert per_query["q2.jpg"] == {
        "name": "q2.jpg",
        "registered": False,
        "position_error": None,
        "rotation_error_deg": None,
    }
    assert result["time_ms"]["median"] == pytest.approx(25.0)


def test_no_query_registered(fake_run):
    write_poses(fake_run / "poses.txt", {})
    result = run_evaluate(fake_run)
    assert result["registered"] == 0
    assert all(v == 0.0 for v in result["recall"].values())
    assert result["position_error"]["p50"] is None


def test_map_bytes_from_attributes(fake_run):
    b = run_evaluate(fake_run)["map_bytes"]
    assert b["total"] == 30064 and b["fixed"] == 22064 and b["vocabulary"] == 512000
    assert b["compression_ratio"] == pytest.approx(1002064 / 30064)
    assert (b["num_full_points"], b["num_compressed_points"]) == (30, 70)


def run_files(run):
    """The files evaluate's main() reads and writes for the fake run, in its argument order."""
    names = ("poses.txt", "gt.txt", "queries.h5", "localization.csv", "map.h5", "eval.json", "eval.md")
    return [run / name for name in names]


def test_main_writes_json_and_markdown(fake_run):
    evaluate_main("fake", *run_files(fake_run), [[0.5, 5]])
    assert json.loads((fake_run / "eval.json").read_text())["recall"] == {"0.5m_5deg": 0.5}
    assert "registered: 2/4 (50.0%)" in (fake_run / "eval.md").read_text()


# ---- sweep variants: failures are results ---------------------------------


def test_failed_step_is_recorded_and_propagated(tmp_path):
    out = tmp_path / "map.h5"
    status = run_step(
        "compress",
        [sys.executable, "-c", "import sys; print('budget too small'); sys.exit(1)"],
        tmp_path / "compress.json",
        tmp_path / "compress.log",
        [out],
    )
    assert status == {"status": "failed", "stage": "compress", "reason": "budget too small"}
    assert out.exists() and out.stat().st_size == 0
    poses, csv_path = tmp_path / "poses.txt", tmp_path / "localization.csv"
    down = run_step(
        "localize",
        [sys.executable, "-c", "raise SystemExit('must not run')"],
        tmp_path / "localize.json",
        tmp_path / "localize.log",
        [poses, csv_path],
        after=tmp_path / "compress.json",
    )
    assert down["stage"] == "compress" and down["reason"] == "budget too small"
    assert poses.stat().st_size == 0 and csv_path.stat().st_size == 0
    result = evaluate_variant(
        "fake",
        tmp_path / "localize.json",
        poses,
        tmp_path / "gt.txt",
        tmp_path / "q.h5",
        csv_path,
        out,
        tmp_path / "eval.json",
        tmp_path / "eval.md",
        [[0.5, 5]],
    )
    assert result["status"] == "failed"
    assert json.loads((tmp_path / "eval.json").read_text())["reason"] == "budget too small"
    assert "failed at compress" in (tmp_path / "eval.md").read_text()


def test_ok_step_and_ok_variant(fake_run):
    status = run_step(
        "localize", [sys.executable, "-c", "print('fine')"], fake_run / "localize.json", fake_run / "localize.log", []
    )
    assert status["status"] == "ok"
    result = evaluate_variant("fake", fake_run / "localize.json", *run_files(fake_run), [[0.5, 5]])
    assert result["status"] == "ok" and result["registered"] == 2
    assert json.loads((fake_run / "eval.json").read_text())["status"] == "ok"


def test_points_basis_budget(tmp_path):
    with h5py.File(tmp_path / "ref.h5", "w") as f:
        f.attrs["uncompressed_bytes"] = 1_000_000
        f.attrs["fixed_bytes"] = 20_000
    b = map_basis_budget(0.01, tmp_path / "ref.h5")
    # fixed + 1% of the 980,000 point bytes (+1 byte of rounding)
    assert b * 1_000_000 == pytest.approx(20_000 + 9_800 + 1)
    command = with_points_basis(
        ["compress", "--compression.budget=0.01", "--compression.method=hybrid"], tmp_path / "ref.h5"
    )
    assert command[0] == "compress" and command[2] == "--compression.method=hybrid"
    assert float(command[1].split("=")[1]) == pytest.approx(b)


# ---- device bytes: map plus the vocabulary share ----------------------------


def test_device_bytes_count_the_vocabulary_whole_or_shared(fake_run):
    from evaluate import device_bytes

    result = run_evaluate(fake_run)
    d = result["device_bytes"]
    assert d == {
        "total": 30064 + 512000,
        "map": 30064,
        "vocabulary": 512000,
        "vocabulary_file": 512000,
        "vocabulary_shared_by": 1,
    }
    assert result["map_bytes"]["total"] == 30064 and result["map_bytes"]["vocabulary"] == 512000
    shared = evaluate(
        "fake",
        fake_run / "poses.txt",
        fake_run / "gt.txt",
        fake_run / "queries.h5",
        fake_run / "localization.csv",
        fake_run / "map.h5",
        [[0.5, 5]],
        vocabulary_scenes=4,
    )
    assert shared["device_bytes"]["vocabulary"] == 128000
    assert shared["device_bytes"]["total"] == 30064 + 128000
    assert shared["device_bytes"]["vocabulary_shared_by"] == 4
    assert device_bytes(10, 3, 2)["total"] == 12  # 10 + 1.5, rounded half to even
    with pytest.raises(ValueError):
        device_bytes(10, 3, 0)


def test_fixed_length_string_attributes_are_decoded(fake_run):
    with h5py.File(fake_run / "map.h5", "a") as f:
        f.attrs["method"] = np.bytes_(b"hybrid")
    assert run_evaluate(fake_run)["map_bytes"]["method"] == "hybrid"
