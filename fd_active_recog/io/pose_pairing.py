"""Pairing camera images with camera poses by time stamp, and judging when the camera stands still.

An arm driver may stamp its pose messages on its own clock tick rather than with each image's
stamp, and at its own rate (30 Hz, 500 Hz). An image takes the pose of equal stamp (within a
tolerance) or, failing that, the pose interpolated at its stamp between the two poses that
bracket it (linear in position, slerp in rotation), when both lie within a window of it. After
the newest pose an image may take that pose only while the camera stands still.

Stillness is a speed, not a per-frame step: the camera stands still at a stamp when every pair
of consecutive poses in the `settle_time` before it moved slower than both speed limits, so the
rule means the same at 5 Hz and at 500 Hz. The recognizer node and bag replay both use it.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..geometry.frames import make_transform, poses_close

# Defaults shared by the recognizer node's parameters and bag replay.
PAIR_TOLERANCE_S = 0.001  # an image and a pose this close in stamp belong together
PAIR_WINDOW_S = 0.2  # how far the poses that bracket an image may lie from its stamp
SETTLE_TIME_S = 0.3  # the camera must have been still this long
SETTLE_SPEED = 0.01  # m/s: slower than this the camera counts as still
SETTLE_ANGULAR_SPEED_DEG = 2.5  # deg/s
# Two camera poses closer than both of these are the same view: the arm has not left it, or has
# reached a request. Well below the planner's least separation of views (5 degrees, 4 cm at 0.45 m).
SAME_VIEW_TRANSLATION = 0.01  # m
SAME_VIEW_ROTATION_DEG = 3.0


@dataclass(frozen=True)
class Stillness:
    """When the camera stands still: slower than both speeds over the last `settle_time` seconds."""

    settle_time: float = SETTLE_TIME_S
    max_speed: float = SETTLE_SPEED
    max_angular_speed_deg: float = SETTLE_ANGULAR_SPEED_DEG

    def __post_init__(self) -> None:
        if not (self.settle_time >= 0 and self.max_speed > 0 and self.max_angular_speed_deg > 0):
            raise ConfigError("stillness: settle_time must be >= 0 and the speed limits > 0")


def same_view(a: np.ndarray, b: np.ndarray) -> bool:
    """True when two camera poses are one view (closer than SAME_VIEW_TRANSLATION and _ROTATION_DEG)."""
    return poses_close(a, b, SAME_VIEW_TRANSLATION, SAME_VIEW_ROTATION_DEG)


def interpolate_pose(a: np.ndarray, b: np.ndarray, fraction: float) -> np.ndarray:
    """The pose `fraction` of the way from a to b: linear in translation, slerp in rotation."""
    turn = Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).as_rotvec()
    R = a[:3, :3] @ Rotation.from_rotvec(fraction * turn).as_matrix()
    return make_transform(R, (1.0 - fraction) * a[:3, 3] + fraction * b[:3, 3])


def pose_speeds(a: np.ndarray, b: np.ndarray, seconds: float) -> tuple[float, float]:
    """(m/s, deg/s) of a camera that went from pose a to pose b in `seconds`."""
    cos = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    angle = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return float(np.linalg.norm(b[:3, 3] - a[:3, 3])) / seconds, angle / seconds


class PoseHistory:
    """Camera poses in stamp order, answering "which pose was this image taken from?" and "was the
    camera still then?"."""

    def __init__(self, tolerance_ns: int = round(PAIR_TOLERANCE_S * 1e9), window_ns: int = round(PAIR_WINDOW_S * 1e9),
                 stillness: Stillness = Stillness(), max_poses: int | None = None,
                 max_age_ns: int | None = None) -> None:
        """`max_poses` and `max_age_ns` (behind the newest stamp) bound the memory of a live stream."""
        self.max_poses = max_poses
        self.max_age_ns = max_age_ns
        self.tolerance_ns = tolerance_ns
        self.window_ns = window_ns
        self.stillness = stillness
        self.stamps: list[int] = []
        self.poses: list[np.ndarray] = []

    def add(self, stamp_ns: int, T: np.ndarray) -> None:
        """Record a pose (out-of-order stamps are placed in order; a repeated stamp replaces)."""
        i = bisect_left(self.stamps, stamp_ns)
        if i < len(self.stamps) and self.stamps[i] == stamp_ns:
            self.poses[i] = T
            return
        self.stamps.insert(i, stamp_ns)
        self.poses.insert(i, T)
        drop = 0
        if self.max_poses is not None:
            drop = max(drop, len(self.stamps) - self.max_poses)
        if self.max_age_ns is not None:
            drop = max(drop, bisect_left(self.stamps, self.stamps[-1] - self.max_age_ns))
        if drop:
            del self.stamps[:drop], self.poses[:drop]

    def __len__(self) -> int:
        return len(self.stamps)

    def pose_at(self, stamp_ns: int) -> np.ndarray | None:
        """The pose an image of `stamp_ns` was taken from, or None when it is not known (yet)."""
        i = bisect_left(self.stamps, stamp_ns)
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(self.stamps) and abs(self.stamps[j] - stamp_ns) <= self.tolerance_ns:
                if best is None or abs(self.stamps[j] - stamp_ns) < abs(self.stamps[best] - stamp_ns):
                    best = j
        if best is not None:
            return self.poses[best]
        before, after = i - 1, i
        if before < 0 or stamp_ns - self.stamps[before] > self.window_ns:
            return None
        if after >= len(self.stamps):
            # After the newest pose: that pose holds only while the camera stands still.
            return self.poses[before] if self.still_at(self.stamps[before]) else None
        if self.stamps[after] - stamp_ns > self.window_ns:
            return None
        fraction = (stamp_ns - self.stamps[before]) / (self.stamps[after] - self.stamps[before])
        return interpolate_pose(self.poses[before], self.poses[after], fraction)

    def max_speeds(self, start_ns: int, end_ns: int) -> tuple[float, float] | None:
        """The highest (m/s, deg/s) between consecutive poses over [start, end]; None when the poses
        do not reach back to `start`."""
        first = bisect_right(self.stamps, start_ns) - 1  # the pose at or before the start
        if first < 0:
            return None
        last = min(bisect_left(self.stamps, end_ns), len(self.stamps) - 1)
        speed = angular = 0.0
        for j in range(first, last):
            v, w = pose_speeds(self.poses[j], self.poses[j + 1], (self.stamps[j + 1] - self.stamps[j]) * 1e-9)
            speed, angular = max(speed, v), max(angular, w)
        return speed, angular

    def still_at(self, stamp_ns: int) -> bool:
        """True when the camera moved slower than both limits through the `settle_time` up to `stamp_ns`."""
        s = self.stillness
        speeds = self.max_speeds(stamp_ns - round(s.settle_time * 1e9), stamp_ns)
        return speeds is not None and speeds[0] < s.max_speed and speeds[1] < s.max_angular_speed_deg
