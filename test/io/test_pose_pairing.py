"""Pairing images with camera poses whose stamps differ (an arm that stamps poses on its own tick)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fd_active_recog.geometry.frames import make_transform, rot_z, rotation_angle_deg
from fd_active_recog.io.pose_pairing import PoseHistory, Stillness, interpolate_pose, same_view

MS = 1_000_000


def pose(x: float, yaw: float = 0.0) -> np.ndarray:
    return make_transform(rot_z(yaw), [x, 0.0, 0.5])


def test_same_stamp_wins_and_between_two_poses_the_pose_is_interpolated():
    h = PoseHistory(tolerance_ns=MS)
    for k in range(5):
        h.add(k * 10 * MS, pose(0.1 * k, 0.2 * k))  # moving: 10 cm and 0.2 rad per tick
    assert np.allclose(h.pose_at(20 * MS), pose(0.2, 0.4))
    assert np.allclose(h.pose_at(20 * MS + MS // 2), pose(0.2, 0.4))
    np.testing.assert_allclose(h.pose_at(25 * MS), pose(0.25, 0.5), atol=1e-12)  # slerp and lerp
    assert h.pose_at(-5 * MS) is None  # before the first pose: unknown
    assert h.pose_at(45 * MS) is None  # after the newest while moving: unknown


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_interpolation_ends_at_both_poses_and_turns_at_a_constant_rate(fraction, yaw_a, yaw_b):
    a, b = pose(0.1, yaw_a), pose(0.3, yaw_b)
    np.testing.assert_allclose(interpolate_pose(a, b, 0.0), a, atol=1e-9)
    np.testing.assert_allclose(interpolate_pose(a, b, 1.0), b, atol=1e-9)
    mid = interpolate_pose(a, b, fraction)
    whole = rotation_angle_deg(a[:3, :3], b[:3, :3])
    # abs 1e-5 degrees: an angle from arccos of a trace resolves ~1e-6 degrees at best (hypothesis
    # found a 6e-8 rad turn whose fraction came out as 0).
    assert rotation_angle_deg(a[:3, :3], mid[:3, :3]) == pytest.approx(fraction * whole, abs=1e-5)
    assert mid[0, 3] == pytest.approx(0.1 + 0.2 * fraction)


def test_the_poses_around_an_image_must_lie_inside_the_window():
    sparse = PoseHistory(tolerance_ns=MS, window_ns=20 * MS)
    sparse.add(0, pose(0.3))
    sparse.add(100 * MS, pose(0.3))
    assert sparse.pose_at(50 * MS) is None  # both poses further than the window


def test_stillness_is_a_speed_whatever_the_pose_rate():
    still = Stillness(settle_time=0.3, max_speed=0.01, max_angular_speed_deg=2.5)
    for hz in (5, 30, 500):
        slow, fast = PoseHistory(stillness=still), PoseHistory(stillness=still)
        for k in range(int(hz)):  # one second of poses
            t = round(k * 1e9 / hz)
            slow.add(t, pose(0.005 * k / hz))  # 5 mm/s: still
            fast.add(t, pose(1.0 * k / hz))  # 1 m/s: moving, even at 500 Hz (2 mm a pose)
        end = round((hz - 1) * 1e9 / hz)
        assert slow.still_at(end) and not fast.still_at(end), hz
    turning = PoseHistory(stillness=still)
    for k in range(30):
        turning.add(round(k * 1e9 / 30), pose(0.3, np.radians(10.0) * k / 30))  # 10 deg/s on the spot
    assert not turning.still_at(round(29 * 1e9 / 30))


def test_stillness_needs_the_whole_settle_time_of_poses():
    h = PoseHistory(stillness=Stillness(settle_time=0.3))
    h.add(0, pose(0.0))
    h.add(100 * MS, pose(0.0))
    assert not h.still_at(200 * MS)  # the poses reach back 0.2 s only
    h.add(400 * MS, pose(0.0))
    assert h.still_at(400 * MS)
    h.add(450 * MS, pose(0.01))  # 20 cm/s in the last 50 ms
    assert not h.still_at(450 * MS) and h.still_at(400 * MS)


def test_after_the_newest_pose_it_holds_only_while_still():
    h = PoseHistory(tolerance_ns=MS, window_ns=100 * MS, stillness=Stillness(settle_time=0.1))
    for k in range(5):
        h.add(k * 33 * MS, pose(0.3))
    np.testing.assert_allclose(h.pose_at(150 * MS), pose(0.3))  # 18 ms after the newest: still
    assert h.pose_at(300 * MS) is None  # beyond the window
    moving = PoseHistory(tolerance_ns=MS, window_ns=100 * MS, stillness=Stillness(settle_time=0.1))
    for k in range(5):
        moving.add(k * 33 * MS, pose(0.01 * k))
    assert moving.pose_at(150 * MS) is None


def test_same_view_tolerates_jitter_not_a_move():
    assert same_view(pose(0.3), pose(0.3005, 0.001))
    assert not same_view(pose(0.3), pose(0.32)) and not same_view(pose(0.3), pose(0.3, np.radians(5)))


@given(st.permutations(list(range(12))))
def test_order_of_arrival_does_not_matter(order):
    h = PoseHistory(tolerance_ns=MS, max_poses=100)
    for k in order:
        h.add(k * 10 * MS, pose(0.01 * k))
    assert h.stamps == sorted(h.stamps) and len(h) == 12
    for k in range(12):
        assert np.allclose(h.pose_at(k * 10 * MS), pose(0.01 * k))


def test_memory_is_bounded():
    h = PoseHistory(max_poses=10)
    for k in range(50):
        h.add(k, pose(0.0))
    assert len(h) == 10 and h.stamps[0] == 40


def test_node_parameter_rules_never_raise():
    """A rule that cannot read a value (a list of strings for a position) is a refusal, not a crash."""
    from fd_active_recog.config import finite_vector, positive
    from fd_active_recog.errors import ConfigError
    from fd_active_recog.ros.node_main import Param, checked_parameter

    spec = {"base_xy": Param([-0.5, 0.0], finite_vector(2), "two numbers"), "timeout": Param(5.0, positive, "> 0")}
    for name, value in (("base_xy", ["a", "b"]), ("base_xy", [True, False]), ("base_xy", [1.0]),
                        ("timeout", float("inf")), ("timeout", 0.0)):
        with pytest.raises(ConfigError, match=name):
            checked_parameter(spec, name, value)
    assert checked_parameter(spec, "timeout", 3) == 3.0


def test_memory_is_bounded_by_age_too():
    h = PoseHistory(max_age_ns=100 * MS)
    for k in range(50):
        h.add(k * 10 * MS, pose(0.0))
    assert h.stamps[0] == 390 * MS and h.stamps[-1] == 490 * MS
