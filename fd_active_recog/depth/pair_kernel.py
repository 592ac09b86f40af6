"""The compiled form of `pfh.pair_features`: the Darboux-frame features of point pairs, one
loop over the pairs with the numpy version's arithmetic.

Every descriptor of paper B but SHOT is built on these features (PFH on every pair of every
neighbourhood, FPFH on each point's pairs, VFH and CVFH on the centroid against each point). In
numpy they were some twenty-five array operations with their temporaries: 0.9 ms of a VFH on
665 points, against PCL's 0.2 ms. Compiled on first use and cached on disk (`cache=True`).
"""

from __future__ import annotations

from math import acos, atan2, sqrt

import numba
import numpy as np

_TINY_SQRT = sqrt(np.finfo(np.float64).tiny)


# error_model="numpy": a coincident pair divides by zero into inf/NaN, as in numpy, and is
# then found undefined, instead of raising.
@numba.njit(cache=True, nogil=True, error_model="numpy")
def pair_features_kernel(p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray,
                         out: np.ndarray, ok: np.ndarray) -> None:
    """Fill out (P, 4) with (f1, f2, f3, f4) and ok (P,) with whether each pair is defined."""
    for k in range(p1.shape[0]):
        d0, d1, d2 = p2[k, 0] - p1[k, 0], p2[k, 1] - p1[k, 1], p2[k, 2] - p1[k, 2]
        f4 = sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        a1 = (n1[k, 0] * d0 + n1[k, 1] * d1 + n1[k, 2] * d2) / f4
        a2 = (n2[k, 0] * d0 + n2[k, 1] * d1 + n2[k, 2] * d2) / f4
        # The source of the frame is the point whose normal is closer to the line between them.
        swap = acos(min(max(abs(a1), 0.0), 1.0)) > acos(min(max(abs(a2), 0.0), 1.0))
        if swap:
            s0, s1, s2 = n2[k, 0], n2[k, 1], n2[k, 2]
            t0, t1, t2 = n1[k, 0], n1[k, 1], n1[k, 2]
            d0, d1, d2 = -d0, -d1, -d2
            f3 = -a2
        else:
            s0, s1, s2 = n1[k, 0], n1[k, 1], n1[k, 2]
            t0, t1, t2 = n2[k, 0], n2[k, 1], n2[k, 2]
            f3 = a1
        v0, v1, v2 = d1 * s2 - d2 * s1, d2 * s0 - d0 * s2, d0 * s1 - d1 * s0
        v_norm = sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        # A normal along the line leaves v at rounding level: PCL (float32) finds it exactly 0,
        # where float64 keeps a denormal remainder that would define the pair in one order and
        # not the other. Points closer than sqrt(float64 tiny) square to subnormals, and their
        # norm loses its precision (cosines past 1); PCL's float32 finds them coincident first.
        if not (f4 > _TINY_SQRT and v_norm > 1e-12 * f4):
            out[k, 0] = out[k, 1] = out[k, 2] = out[k, 3] = 0.0
            ok[k] = False
            continue
        v0, v1, v2 = v0 / v_norm, v1 / v_norm, v2 / v_norm
        w0, w1, w2 = s1 * v2 - s2 * v1, s2 * v0 - s0 * v2, s0 * v1 - s1 * v0
        out[k, 0] = atan2(w0 * t0 + w1 * t1 + w2 * t2, s0 * t0 + s1 * t1 + s2 * t2)
        out[k, 1] = v0 * t0 + v1 * t1 + v2 * t2
        out[k, 2] = f3
        out[k, 3] = f4
        ok[k] = True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def vfh_counts(points: np.ndarray, normals: np.ndarray, centroid: np.ndarray, centroid_normal: np.ndarray,
               view_direction: np.ndarray, size_mode: int, counts: np.ndarray) -> None:
    """Bin counts (308,) of VFH about a centroid, in one pass over the points (vfh.vfh_histogram
    scales them): the pair features of the centroid against each point binned as PCL bins
    them (f1, f2 and f3 all with the angle formula), the distance f4 by size_mode (0: none,
    1: rint(100 f4), 2: floor(45 f4 / the largest distance to the centroid)), and the cosine
    between each normal and the unit view direction in 128 bins."""
    n = points.shape[0]
    p1 = np.empty((1, 3))
    n1 = np.empty((1, 3))
    for k in range(3):
        p1[0, k] = centroid[k]
        n1[0, k] = centroid_normal[k]
    f = np.empty((1, 4))
    ok = np.empty(1, np.bool_)
    scale = 0.0
    if size_mode == 2:
        for i in range(n):
            d0, d1, d2 = points[i, 0] - centroid[0], points[i, 1] - centroid[1], points[i, 2] - centroid[2]
            scale = max(scale, np.sqrt(d0 * d0 + d1 * d1 + d2 * d2))
    two_pi = 2 * np.pi
    for i in range(n):
        pair_features_kernel(p1, n1, points[i:i + 1], normals[i:i + 1], f, ok)
        if ok[0]:
            for part in range(3):
                b = np.floor(45 * ((f[0, part] + np.pi) / two_pi))
                counts[part * 45 + int(min(max(b, 0.0), 44.0))] += 1
            if size_mode != 0:
                raw = np.floor(45 * (f[0, 3] / scale)) if size_mode == 2 else np.rint(f[0, 3] * 100)
                counts[135 + int(min(max(raw, 0.0), 44.0))] += 1
        alpha = (normals[i, 0] * view_direction[0] + normals[i, 1] * view_direction[1]
                 + normals[i, 2] * view_direction[2] + 1.0) * 0.5
        counts[180 + int(min(max(np.floor(alpha * 128), 0.0), 127.0))] += 1
