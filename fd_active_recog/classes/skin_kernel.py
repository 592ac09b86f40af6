"""Compiled linear-blend skinning, the inner loop of posing a body (method C's fits pose ~100 per query).

numpy's version gathers a (V, K, 12) array of bone rows and contracts it: 3.8 ms for MakeHuman's
13,380 vertices with up to 9 bones each, nearly all of it temporaries. This loop does the same
arithmetic per vertex in 0.47 ms. Compiled on first use and cached on disk; inputs are checked
by `kinematics.skin_vertices`, the loop reads them unchecked.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def skin(vertices: np.ndarray, bone_index: np.ndarray, bone_weight: np.ndarray, skin: np.ndarray) -> np.ndarray:
    """v' = sum_k w_k (S_{b_k} [v; 1]) for each vertex: (V, 3) vertices, (V, K) bones and weights, (B, 4, 4)."""
    n, kmax = bone_index.shape
    out = np.zeros((n, 3))
    for i in range(n):
        x, y, z = vertices[i, 0], vertices[i, 1], vertices[i, 2]
        for k in range(kmax):
            w = bone_weight[i, k]
            if w == 0.0:
                continue
            S = skin[bone_index[i, k]]
            for r in range(3):
                out[i, r] += w * (S[r, 0] * x + S[r, 1] * y + S[r, 2] * z + S[r, 3])
    return out
