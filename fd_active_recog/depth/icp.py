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
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from ..geometry.frames import invert_transform, make_transform


@dataclass(frozen=True)
class IcpParams:
    """Iterations, trimming and model sampling of the ICP refinement."""

    iterations: int = 30
    max_pair_distance: float = 0.01  # metres
    model_points: int = 6000
    tolerance: float = 1e-6  # stop when the update moves less than this (metres or radians)


@dataclass(frozen=True)
class SurfaceSamples:
    """Points and unit normals spread evenly over a mesh (the ICP target), with their KD-tree."""

    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray, count: int, seed: int = 0) -> SurfaceSamples:
        """`count` area-uniform samples of the mesh (deterministic for a seed)."""
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        points, face = trimesh.sample.sample_surface(mesh, count, seed=seed)
        return cls(np.asarray(points), np.asarray(mesh.face_normals[face]), cKDTree(points))


def point_to_plane_rms(samples: SurfaceSamples, observed_obj: np.ndarray,
                       max_pair_distance: float) -> tuple[float, int]:
    """RMS point-to-plane distance of observed points (model frame) within the pairing distance, and their count."""
    d, j = samples.tree.query(observed_obj, distance_upper_bound=max_pair_distance)
    ok = np.isfinite(d)
    if not ok.any():
        return float("inf"), 0
    r = np.einsum("ij,ij->i", observed_obj[ok] - samples.points[j[ok]], samples.normals[j[ok]])
    return float(np.sqrt(np.mean(r * r))), int(ok.sum())


def icp_point_to_plane(samples: SurfaceSamples, observed_world: np.ndarray, T_world_model: np.ndarray,
                       params: IcpParams = IcpParams()) -> tuple[np.ndarray, float, float]:
    """(refined T_world_model, RMS before, RMS after) of point-to-plane ICP; RMS in metres."""
    T = np.asarray(T_world_model, float).copy()
    before = point_to_plane_rms(samples, _to_model(T, observed_world), params.max_pair_distance)[0]
    for _ in range(params.iterations):
        q = _to_model(T, observed_world)
        d, j = samples.tree.query(q, distance_upper_bound=params.max_pair_distance)
        ok = np.isfinite(d)
        if ok.sum() < 6:
            break
        q, m, n = q[ok], samples.points[j[ok]], samples.normals[j[ok]]
        A = np.hstack([np.cross(q, n), n])  # d(residual)/d(omega, t) of q -> q + omega x q + t
        b = -np.einsum("ij,ij->i", q - m, n)
        x, *_ = np.linalg.lstsq(A, b, rcond=None)
        delta = make_transform(Rotation.from_rotvec(x[:3]).as_matrix(), x[3:])
        # The update moves the observed points in the model frame: T^-1 <- delta T^-1.
        T = T @ invert_transform(delta)
        if np.linalg.norm(x) < params.tolerance:
            break
    after = point_to_plane_rms(samples, _to_model(T, observed_world), params.max_pair_distance)[0]
    if not after <= before:
        return np.asarray(T_world_model, float), before, before
    return T, before, after


def _to_model(T_world_model: np.ndarray, points_world: np.ndarray) -> np.ndarray:
    T = invert_transform(T_world_model)
    return points_world @ T[:3, :3].T + T[:3, 3]
