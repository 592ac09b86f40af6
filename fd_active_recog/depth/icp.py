"""Pose from depth (B): point-to-plane ICP of a mesh against the observed clouds.

The observed points all lie on the model's visible surface, so correspondences go from each
observed point to its nearest model point, and the residual is the distance along that model
point's normal (Chen and Medioni's point-to-plane error). Each iteration solves the linearised
6-DoF update in closed form; pairs farther apart than `max_pair_distance` are left out, which
trims the points a wrong segmentation adds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.ndimage import distance_transform_cdt
from scipy.spatial.transform import Rotation

from ..geometry.frames import invert_transform, make_transform
from .neighbour_kernel import coarsened_side, nearest_within, point_to_plane_system, sample_grid

NORMAL_EQUATIONS_RCOND = 1e-10


@dataclass(frozen=True)
class IcpParams:
    """Iterations, trimming and model sampling of the ICP refinement."""

    iterations: int = 30
    max_pair_distance: float = 0.01  # metres
    model_points: int = 6000
    tolerance: float = 1e-6  # stop when the update moves less than this (metres or radians)
    # Stop when an update changes the mean squared residual, with as many pairs, by less than
    # this fraction (PCL's fitness epsilon, relative): on a cylinder or a sphere the free spin keeps
    # the update from ever reaching `tolerance`; 44 hard-set views took a mean of 15 iterations
    # without this stop, 7 with it.
    fitness_tolerance: float = 1e-3


@dataclass(frozen=True)
class SurfaceSamples:
    """Points and unit normals spread evenly over a mesh (the ICP target), on a search grid."""

    points: np.ndarray
    normals: np.ndarray
    area: float  # of the surface sampled, square metres
    cell: float  # side of the grid's cells, metres
    # neighbour_kernel.sample_grid's (lo, dims, order, cell_start), then each cell's chessboard
    # distance to the nearest occupied cell.
    grid: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray, count: int, seed: int = 0) -> SurfaceSamples:
        """`count` area-uniform samples of the mesh (deterministic for a seed)."""
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        points, face = trimesh.sample.sample_surface(mesh, count, seed=seed)
        return cls.from_points(np.asarray(points), np.asarray(mesh.face_normals[face]), float(mesh.area))

    @classmethod
    def from_points(cls, points: np.ndarray, normals: np.ndarray, area: float) -> SurfaceSamples:
        """Samples of a surface of `area` square metres; the grid's cells are about two sample
        spacings wide, so that a query near the surface finds its nearest in the 27 cells
        around it (1-4 spacings measured: 1.5-3 the fastest, within 10 %)."""
        points = np.ascontiguousarray(points, np.float64)
        extent = points.max(axis=0) - points.min(axis=0) if len(points) else np.zeros(3)
        cell = 2.0 * float(np.sqrt(area / max(len(points), 1))) if area > 0 else 0.0
        cell = coarsened_side(extent, max(cell, 1e-6 * max(float(extent.max()), 1e-3)), len(points))
        lo, dims, order, cell_start = sample_grid(points, cell)
        empty = np.diff(cell_start).reshape(tuple(dims)) == 0
        rings = distance_transform_cdt(empty, metric="chessboard") if empty.any() else np.zeros(empty.shape)
        return cls(points, np.ascontiguousarray(normals, np.float64), float(area), cell,
                   (lo, dims, order, cell_start, np.ascontiguousarray(rings, np.int64).ravel()))

    def every(self, stride: int) -> SurfaceSamples:
        """Every `stride`-th sample (still area-uniform: the samples come in random order), on a
        grid of its own."""
        return SurfaceSamples.from_points(self.points[::stride], self.normals[::stride], self.area)

    def nearest(self, queries: np.ndarray, bound: float) -> tuple[np.ndarray, np.ndarray]:
        """(distance, index) of each query's nearest sample closer than `bound`; (inf, len(points))
        where none is (cKDTree.query's convention)."""
        if not (np.isfinite(bound) and bound > 0):
            raise ValueError(f"the nearest-sample search needs a positive, finite bound, got {bound}")
        q = np.ascontiguousarray(queries, np.float64).reshape(-1, 3)
        return nearest_within(self.points, *self.grid, self.cell, q, float(bound))

    def point_to_plane(self, queries: np.ndarray, bound: float) -> tuple[np.ndarray, np.ndarray, int, float]:
        """neighbour_kernel.point_to_plane_system of queries (model frame) against these samples:
        (A^T A, A^T b, pairs, sum of squared residuals) of the pairs closer than `bound`."""
        q = np.ascontiguousarray(queries, np.float64).reshape(-1, 3)
        return point_to_plane_system(self.points, self.normals, *self.grid, self.cell, q, float(bound))


def icp_point_to_plane(samples: SurfaceSamples, observed_world: np.ndarray, T_world_model: np.ndarray,
                       params: IcpParams = IcpParams()) -> tuple[np.ndarray, float, float]:
    """(refined T_world_model, RMS before, RMS after) of point-to-plane ICP; RMS in metres."""
    T0 = np.asarray(T_world_model, float)
    T, mse_prev, pairs_prev, before, x = T0.copy(), np.inf, -1, None, None
    for k in range(params.iterations + 1):
        # The system at the current pose also gives its residual: one search per iteration.
        AtA, Atb, pairs, ss = samples.point_to_plane(_to_model(T, observed_world), params.max_pair_distance)
        mse = ss / pairs if pairs else np.inf
        if before is None:
            before = float(np.sqrt(mse))
        # Settled: the last update moved almost nothing, or changed the residual by a negligible
        # fraction with as many pairs as before (a pair entering or leaving the bound changes
        # the residual for another reason, and does not count).
        settled = x is not None and (np.linalg.norm(x) < params.tolerance or (
            pairs == pairs_prev and abs(mse_prev - mse) < params.fitness_tolerance * mse_prev))
        if pairs < 6 or k == params.iterations or settled:
            break
        # The normal equations of the pairs' rows (q x n, n), solved for the least-norm update
        # where the pairs leave a motion free (a plane's slide and spin). Squaring the system
        # squares its singular values: a free direction's rounding noise (~1e-15 of the largest)
        # would pass lstsq's default cutoff and add millimetres of motion that changes no
        # residual, so directions below 1e-10 of the largest (1e-5 of A's) count as free.
        x, *_ = np.linalg.lstsq(AtA, Atb, rcond=NORMAL_EQUATIONS_RCOND)
        delta = make_transform(Rotation.from_rotvec(x[:3]).as_matrix(), x[3:])
        # The update moves the observed points in the model frame: T^-1 <- delta T^-1.
        mse_prev, pairs_prev = mse, pairs
        T = T @ invert_transform(delta)
    after = float(np.sqrt(mse))
    if not after <= before:
        return T0.copy(), before, before
    return T, before, after


def _to_model(T_world_model: np.ndarray, points_world: np.ndarray) -> np.ndarray:
    T = invert_transform(T_world_model)
    return points_world @ T[:3, :3].T + T[:3, 3]
