import numpy as np
import pytest

from text_formats import (
    Camera,
    FormatError,
    Pose,
    quaternion_to_rotation,
    read_intrinsics,
    read_name_list,
    read_poses,
    rotation_to_quaternion,
    write_intrinsics,
    write_poses,
)


def random_rotation(rng):
    q = rng.normal(size=4)
    return quaternion_to_rotation(q / np.linalg.norm(q))


def test_quaternion_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(100):
        R = random_rotation(rng)
        assert np.allclose(quaternion_to_rotation(rotation_to_quaternion(R)), R, atol=1e-12)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_poses_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    poses = {}
    for i in range(5):
        q = rotation_to_quaternion(random_rotation(rng))
        poses[f"sub/img_{i}.jpg"] = Pose(q, rng.normal(size=3))
    write_poses(tmp_path / "poses.txt", poses)
    back = read_poses(tmp_path / "poses.txt")
    assert list(back) == list(poses)
    for name, pose in poses.items():
        assert np.allclose(back[name].qvec, pose.qvec, atol=1e-11)
        assert np.allclose(back[name].tvec, pose.tvec, atol=1e-11)
    # No header line: hloc's readers take every line as `name qw qx qy qz tx ty tz`.
    for line in (tmp_path / "poses.txt").read_text().splitlines():
        name, *values = line.split()
        assert len(values) == 7 and name in poses
        [float(v) for v in values]
    write_poses(tmp_path / "empty.txt", {})
    assert (tmp_path / "empty.txt").read_text() == ""


def test_pose_center_is_minus_rt_t():
    R = quaternion_to_rotation(np.array([0.9, 0.1, -0.3, 0.2]))
    center = np.array([1.0, 2.0, 3.0])
    pose = Pose(rotation_to_quaternion(R), -R @ center)
    assert np.allclose(pose.center(), center)


def test_intrinsics_round_trip(tmp_path):
    cameras = {
        "a.jpg": Camera("PINHOLE", 640, 480, (500.0, 501.0, 320.0, 240.0)),
        "b.jpg": Camera("SIMPLE_RADIAL", 1600, 1200, (1200.0, 800.0, 600.0, -0.01)),
    }
    write_intrinsics(tmp_path / "intrinsics.txt", cameras)
    assert read_intrinsics(tmp_path / "intrinsics.txt") == cameras


@pytest.mark.parametrize(
    "line, message",
    [
        ("a.jpg 1 0 0 0 1 2", "8 fields"),
        ("a.jpg 2 0 0 0 1 2 3", "norm"),
        ("a.jpg 1 0 0 x 1 2 3", "could not convert"),
        ("a.jpg 1 0 0 0 1 2 nan", "non-finite"),
    ],
)
def test_bad_pose_lines_name_file_and_line(tmp_path, line, message):
    path = tmp_path / "poses.txt"
    path.write_text("# header\n\n" + line + "\n")
    with pytest.raises(FormatError, match=message) as err:
        read_poses(path)
    assert f"{path}:3" in str(err.value)


@pytest.mark.parametrize(
    "line, message",
    [
        ("a.jpg PINHOLE 640 480 500 500 320", "takes 4 parameters"),
        ("a.jpg FISHEYE9 640 480 1 2 3", "unknown camera model"),
        ("a.jpg PINHOLE 0 480 1 2 3 4", "positive"),
    ],
)
def test_bad_intrinsics(tmp_path, line, message):
    path = tmp_path / "intrinsics.txt"
    path.write_text(line + "\n")
    with pytest.raises(FormatError, match=message):
        read_intrinsics(path)


def test_duplicates_and_missing_file(tmp_path):
    path = tmp_path / "list.txt"
    path.write_text("a.jpg\nb.jpg\na.jpg\n")
    with pytest.raises(FormatError, match="duplicate"):
        read_name_list(path)
    with pytest.raises(FormatError, match="cannot read"):
        read_poses(tmp_path / "missing.txt")
