"""Depth views of simple meshes, rendered with the package's z-buffer, for the depth tests."""

import numpy as np
import trimesh

from fd_active_recog.geometry.camera import intrinsics_for_fov
from fd_active_recog.objects.render import rasterize_depth

CAMERA = intrinsics_for_fov(320, 240, 60.0)


def depth_view(mesh: trimesh.Trimesh, R: np.ndarray, distance: float = 0.45) -> np.ndarray:
    """Depth image of the mesh rotated by R, its centre `distance` ahead of the camera."""
    V = (mesh.vertices - mesh.bounding_box.centroid) @ R.T + [0.0, 0.0, distance]
    return rasterize_depth(V, mesh.faces, CAMERA)


def rotation(seed: int) -> np.ndarray:
    """A random rotation (deterministic for a seed)."""
    from scipy.spatial.transform import Rotation

    return Rotation.random(random_state=seed).as_matrix()
