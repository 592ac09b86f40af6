"""Binary test silhouettes shared by the chamfer and fitting tests."""

from __future__ import annotations

import cv2
import numpy as np


def blobs(seed: int, size: int = 64) -> np.ndarray:
    """Three random filled ellipses (uint8 0/1), the union a silhouette with corners and concavities."""
    rng = np.random.default_rng(seed)
    m = np.zeros((size, size), np.uint8)
    for _ in range(3):
        c = tuple(int(v) for v in rng.integers(18, size - 18, 2))
        axes = tuple(int(v) for v in rng.integers(5, 14, 2))
        cv2.ellipse(m, c, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    return m
