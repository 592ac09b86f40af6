"""The compiled inner loop of `SilhouetteMesh.render`: face orientations, live edges and their scan.

The same arithmetic as `render._scan_outline` and the numpy steps of `SilhouetteMesh.render`, in
one pass per stage instead of some thirty array operations: a render of a 16k-face scan makes
about 7,000 live edges, and numpy's cost there was its temporaries and fixed per-call costs, not
the arithmetic. The comparisons are written without branches: on a rough scan a face's
orientation is close to a coin toss, and mispredicted branches cost more than the products.

`face_planes` recomputes the face planes of a mesh whose vertices moved (a posed body, method C's
fits), the one per-pose step `SilhouetteMesh.moved` needs.

Compiled on first use and cached on disk by numba (`cache=True`), so a process pays the compile
(about a second) once per machine, not once per run.
"""

from __future__ import annotations

from math import ceil, floor

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def render_outline(normals: np.ndarray, offsets: np.ndarray, pair_faces: np.ndarray, pair_sense: np.ndarray,
                   pair_ends: np.ndarray, other_ends: np.ndarray, other_edge: np.ndarray, other_face: np.ndarray,
                   other_sense: np.ndarray, vertices: np.ndarray, closed: bool, R: np.ndarray, t: np.ndarray,
                   fx: float, fy: float, cx: float, cy: float, height: int, width: int,
                   tolerance: float) -> tuple[int, int, np.ndarray]:
    """(row, col, crop) of the silhouette of a `SilhouetteMesh`'s arrays under x -> R x + t: the
    2-chain's live edges (render.py's module docstring) scan-converted inside their bounding box."""
    # Face orientation: the sign of n . A - n . c for the camera centre c in the mesh's frame.
    c0 = -(R[0, 0] * t[0] + R[1, 0] * t[1] + R[2, 0] * t[2])
    c1 = -(R[0, 1] * t[0] + R[1, 1] * t[1] + R[2, 1] * t[2])
    c2 = -(R[0, 2] * t[0] + R[1, 2] * t[1] + R[2, 2] * t[2])
    n_faces = normals.shape[0]
    orientation = np.empty(n_faces, np.int8)
    for f in range(n_faces):
        side = offsets[f] - (normals[f, 0] * c0 + normals[f, 1] * c1 + normals[f, 2] * c2)
        o = np.int8(side > tolerance) - np.int8(side < -tolerance)
        orientation[f] = min(o, np.int8(0)) if closed else o
    # Every vertex projected: contiguous, and cheaper than projecting the live edges' ends.
    n_vertices = vertices.shape[0]
    u = np.empty(n_vertices)
    v = np.empty(n_vertices)
    for j in range(n_vertices):
        x = R[0, 0] * vertices[j, 0] + R[0, 1] * vertices[j, 1] + R[0, 2] * vertices[j, 2] + t[0]
        y = R[1, 0] * vertices[j, 0] + R[1, 1] * vertices[j, 1] + R[1, 2] * vertices[j, 2] + t[1]
        z = R[2, 0] * vertices[j, 0] + R[2, 1] * vertices[j, 1] + R[2, 2] * vertices[j, 2] + t[2]
        u[j] = fx * x / z + cx
        v[j] = fy * y / z + cy
    # Live edges: the weight of an edge is the sum of its sides' senses times their faces' orientations.
    n_pairs, n_other = pair_faces.shape[0], other_ends.shape[0]
    end_a = np.empty(n_pairs + n_other, np.int64)
    end_b = np.empty(n_pairs + n_other, np.int64)
    weight = np.empty(n_pairs + n_other, np.float64)
    n = 0
    for p in range(n_pairs):
        w = pair_sense[p, 0] * orientation[pair_faces[p, 0]] + pair_sense[p, 1] * orientation[pair_faces[p, 1]]
        end_a[n], end_b[n], weight[n] = pair_ends[p, 0], pair_ends[p, 1], w
        n += w != 0
    if n_other:
        total = np.zeros(n_other)
        for i in range(other_edge.shape[0]):
            total[other_edge[i]] += other_sense[i] * orientation[other_face[i]]
        for q in range(n_other):
            w = np.rint(total[q])
            end_a[n], end_b[n], weight[n] = other_ends[q, 0], other_ends[q, 1], w
            n += w != 0
    empty = (0, 0, np.zeros((0, 0), np.bool_))
    if n == 0:
        return empty
    # The live edges' bounding box, pixel centres inside the image.
    y_min, y_max, x_min, x_max = np.inf, -np.inf, np.inf, -np.inf
    for i in range(n):
        a, b = end_a[i], end_b[i]
        y_min, y_max = min(y_min, v[a], v[b]), max(y_max, v[a], v[b])
        x_min, x_max = min(x_min, u[a], u[b]), max(x_max, u[a], u[b])
    r0, r1 = max(int(ceil(y_min)), 0), min(int(floor(y_max)), height - 1)
    col0, col1 = max(int(ceil(x_min)), 0), min(int(floor(x_max)), width - 1)
    if r1 < r0 or col1 < col0:
        return empty
    bh, bw = r1 - r0 + 1, col1 - col0 + 1
    # Signed crossings per row, half-open in y (rows y_lo <= y < y_hi), as `render._scan_outline`.
    crossings = np.zeros((bh, bw + 1))
    rows = 0
    for i in range(n):
        ua, ub = u[end_a[i]] - col0, u[end_b[i]] - col0
        va, vb = v[end_a[i]] - r0, v[end_b[i]] - r0
        lo = int(max(ceil(min(va, vb)), 0.0))
        hi = int(min(ceil(max(va, vb)), float(bh)))
        dv = vb - va
        signed = weight[i] * (np.float64(dv > 0) - np.float64(dv < 0))
        for row in range(lo, hi):
            x = ua + (row - va) * (ub - ua) / dv
            crossings[row, int(min(max(ceil(x), 0.0), float(bw)))] += signed
        rows += max(hi - lo, 0)
    if rows == 0:
        return empty
    crop = np.empty((bh, bw), np.bool_)
    for r in range(bh):
        winding = 0.0
        for c in range(bw):
            winding += crossings[r, c]
            crop[r, c] = abs(winding) > 0.5
    return r0, col0, crop


@numba.njit(cache=True, nogil=True)
def face_planes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each face's normal n = (B - A) x (C - A) (not normalised) and offset n . A, for a moved mesh."""
    n = faces.shape[0]
    normals = np.empty((n, 3))
    offsets = np.empty(n)
    for f in range(n):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        ux, uy, uz = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        vx, vy, vz = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        normals[f, 0], normals[f, 1], normals[f, 2] = nx, ny, nz
        offsets[f] = nx * vertices[a, 0] + ny * vertices[a, 1] + nz * vertices[a, 2]
    return normals, offsets
