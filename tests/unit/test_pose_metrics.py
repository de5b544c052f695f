import numpy as np
import pytest

from pose_metrics import pose_errors, percentiles, recall, rotation_error_deg
from text_formats import Pose, quaternion_to_rotation, rotation_to_quaternion


def axis_angle(axis, degrees):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    half = np.radians(degrees) / 2
    return quaternion_to_rotation(np.array([np.cos(half), *(np.sin(half) * axis)]))


def pose_from(R, center):
    return Pose(rotation_to_quaternion(R), -R @ np.asarray(center, float))


def test_rotation_error_of_known_rotation():
    R = axis_angle([0.3, -1, 2], 40)
    assert rotation_error_deg(R @ axis_angle([1, 1, 0], 7.5), R) == pytest.approx(7.5, abs=1e-9)
    assert rotation_error_deg(R, R) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error_deg(axis_angle([0, 0, 1], 180), np.eye(3)) == pytest.approx(180.0)


def test_position_error_after_known_sim3():
    """A pose moved by a known similarity: the centre error is the moved distance."""
    R = axis_angle([1, 2, 3], 25)
    truth = {"q": pose_from(R, [1.0, 2.0, 3.0])}
    scale, R_sim, t_sim = 2.0, axis_angle([0, 0, 1], 90), np.array([0.5, 0, 0])
    moved_center = scale * R_sim @ np.array([1.0, 2.0, 3.0]) + t_sim
    estimate = {"q": pose_from(R, moved_center)}
    [error] = pose_errors(estimate, truth, ["q"])
    assert error.position == pytest.approx(np.linalg.norm(moved_center - [1, 2, 3]))
    assert error.rotation_deg == pytest.approx(0.0, abs=1e-6)


def test_unregistered_queries_count_as_failures():
    R = np.eye(3)
    truth = {n: pose_from(R, [0, 0, 0]) for n in "abcd"}
    estimates = {"a": pose_from(R, [0.1, 0, 0]), "b": pose_from(axis_angle([0, 1, 0], 3), [0.1, 0, 0])}
    errors = pose_errors(estimates, truth, list("abcd"))
    assert [e.registered for e in errors] == [True, True, False, False]
    assert recall(errors, 0.25, 2.0) == 0.25  # only a; b fails on rotation; c, d unregistered
    assert recall(errors, 0.5, 5.0) == 0.5
    assert percentiles([e.position for e in errors])["p50"] == pytest.approx(0.1)


def test_missing_ground_truth_is_an_error():
    with pytest.raises(KeyError, match="no ground-truth pose"):
        pose_errors({}, {}, ["x"])
