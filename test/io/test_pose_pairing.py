"""Pairing images with camera poses whose stamps differ (an arm that stamps poses on its own tick)."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fd_active_recog.geometry.frames import make_transform, rot_z
from fd_active_recog.io.pose_pairing import PoseHistory

MS = 1_000_000


def pose(x: float, yaw: float = 0.0) -> np.ndarray:
    return make_transform(rot_z(yaw), [x, 0.0, 0.5])


def test_same_stamp_wins_and_nearest_within_tolerance():
    h = PoseHistory(tolerance_ns=MS)
    for k in range(5):
        h.add(k * 10 * MS, pose(0.1 * k))  # moving: 10 cm per tick
    assert np.allclose(h.pose_at(20 * MS), pose(0.2))
    assert np.allclose(h.pose_at(20 * MS + MS // 2), pose(0.2))
    assert h.pose_at(25 * MS) is None  # moving between the two poses: unknown


def test_still_camera_pairs_any_stamp_inside_the_window_only():
    h = PoseHistory(tolerance_ns=MS, window_ns=100 * MS)
    for k in range(5):
        h.add(k * 33 * MS, pose(0.3 + 1e-5 * k, 1e-5 * k))  # still, jitter well below 2 mm / 0.5 deg
    assert h.pose_at(50 * MS) is not None
    assert h.pose_at(-5 * MS) is None and h.pose_at(200 * MS) is None  # not bracketed
    sparse = PoseHistory(tolerance_ns=MS, window_ns=20 * MS)
    sparse.add(0, pose(0.3))
    sparse.add(100 * MS, pose(0.3))
    assert sparse.pose_at(50 * MS) is None  # both poses further than the window


def test_turning_on_the_spot_is_not_still():
    h = PoseHistory(tolerance_ns=MS, window_ns=100 * MS)
    h.add(0, pose(0.3, 0.0))
    h.add(40 * MS, pose(0.3, np.radians(5)))
    assert h.pose_at(20 * MS) is None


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
    import pytest

    from fd_active_recog.config import finite_vector, positive
    from fd_active_recog.errors import ConfigError
    from fd_active_recog.ros.node_main import Param, checked_parameter

    spec = {"base_xy": Param([-0.5, 0.0], finite_vector(2), "two numbers"), "timeout": Param(5.0, positive, "> 0")}
    for name, value in (("base_xy", ["a", "b"]), ("base_xy", [True, False]), ("base_xy", [1.0]),
                        ("timeout", float("inf")), ("timeout", 0.0)):
        with pytest.raises(ConfigError, match=name):
            checked_parameter(spec, name, value)
    assert checked_parameter(spec, "timeout", 3) == 3.0
