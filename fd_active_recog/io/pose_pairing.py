"""Pairing camera images with camera poses by time stamp.

An arm driver may stamp its pose messages on its own clock tick rather than with each image's
stamp. An image then has no pose of the same stamp, but while the camera stands still every pose
around it is the pose it was taken from. So an image takes the pose of equal stamp (within a
tolerance) or, failing that, a pose from a still stretch that brackets its stamp.
"""

from __future__ import annotations

from bisect import bisect_left
from collections.abc import Sequence

import numpy as np

from ..geometry.frames import poses_close

# Defaults shared by the recognizer node's parameters and bag replay.
PAIR_TOLERANCE_S = 0.001  # an image and a pose this close in stamp belong together
PAIR_WINDOW_S = 0.2  # how far a still stretch around an image may reach
STILL_TRANSLATION = 0.002  # metres: a camera moving less than this between frames stands still
STILL_ROTATION_DEG = 0.5


class PoseHistory:
    """Camera poses in stamp order, answering "which pose was this image taken from?"."""

    def __init__(self, tolerance_ns: int = round(PAIR_TOLERANCE_S * 1e9), window_ns: int = round(PAIR_WINDOW_S * 1e9),
                 still_translation: float = STILL_TRANSLATION, still_rotation_deg: float = STILL_ROTATION_DEG,
                 max_poses: int | None = None) -> None:
        self.max_poses = max_poses
        self.tolerance_ns = tolerance_ns
        self.window_ns = window_ns
        self.still_translation = still_translation
        self.still_rotation_deg = still_rotation_deg
        self.stamps: list[int] = []
        self.poses: list[np.ndarray] = []

    def add(self, stamp_ns: int, T: np.ndarray) -> None:
        """Record a pose (out-of-order stamps are placed in order)."""
        i = bisect_left(self.stamps, stamp_ns)
        if i < len(self.stamps) and self.stamps[i] == stamp_ns:
            self.poses[i] = T
            return
        self.stamps.insert(i, stamp_ns)
        self.poses.insert(i, T)
        if self.max_poses is not None and len(self.stamps) > self.max_poses:
            del self.stamps[0], self.poses[0]

    def __len__(self) -> int:
        return len(self.stamps)

    def pose_at(self, stamp_ns: int) -> np.ndarray | None:
        """The pose an image of `stamp_ns` was taken from, or None when it is not known."""
        i = bisect_left(self.stamps, stamp_ns)
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(self.stamps) and abs(self.stamps[j] - stamp_ns) <= self.tolerance_ns:
                if best is None or abs(self.stamps[j] - stamp_ns) < abs(self.stamps[best] - stamp_ns):
                    best = j
        if best is not None:
            return self.poses[best]
        before, after = i - 1, i
        if before < 0 or after >= len(self.stamps):
            return None
        if stamp_ns - self.stamps[before] > self.window_ns or self.stamps[after] - stamp_ns > self.window_ns:
            return None
        a, b = self.poses[before], self.poses[after]
        return b if poses_close(a, b, self.still_translation, self.still_rotation_deg) else None


def still_runs(poses: Sequence[np.ndarray], translation: float = STILL_TRANSLATION,
               rotation_deg: float = STILL_ROTATION_DEG) -> list[int]:
    """For each pose of a stream, the number of consecutive poses ending with it between which the
    camera stood still (`poses_close`): 1 where it had just moved, and for the first pose.

    The recognizer node and bag replay both judge "the arm has arrived" by this count.
    """
    runs: list[int] = []
    for k, T in enumerate(poses):
        runs.append(runs[-1] + 1 if k and poses_close(poses[k - 1], T, translation, rotation_deg) else 1)
    return runs
