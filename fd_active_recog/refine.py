"""Final pose refinement: a local 6-DoF pattern search that maximises the silhouette overlap of
the model with every view seen in the episode. The database's viewpoints are discrete (about
12 degrees apart at 320 views); this closes the gap where the mesh is at hand."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .camera import CameraIntrinsics
from .geometry import invert_transform, make_transform
from .render import render_model_silhouette


@dataclass(frozen=True)
class RefineParams:
    """Step sizes and effort of the search."""

    rotation_step_deg: float = 4.0
    translation_step: float = 0.006  # metres
    levels: int = 4  # each level halves the steps
    max_evaluations: int = 400


@dataclass
class ObservedView:
    """A silhouette seen from a known camera pose."""

    mask: np.ndarray
    camera: CameraIntrinsics
    T_world_cam: np.ndarray


def silhouette_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two binary masks (0 when both are empty)."""
    return np.count_nonzero(a & b) / max(np.count_nonzero(a | b), 1)


def mean_iou(
    vertices: np.ndarray, faces: np.ndarray, T_world_centred: np.ndarray, views: list[ObservedView],
    closed: bool = False,
) -> float:
    """Mean IoU of the model's silhouette at a pose with the observed silhouettes (`closed`: see
    `render.rasterize_silhouette`)."""
    total = 0.0
    for v in views:
        T_cam = invert_transform(v.T_world_cam) @ T_world_centred
        total += silhouette_iou(render_model_silhouette(vertices, faces, T_cam, v.camera, closed), v.mask)
    return total / max(len(views), 1)


def keep_distance(T_world_centred: np.ndarray, T_world_cam: np.ndarray, distance: float) -> np.ndarray:
    """The pose moved along its viewing ray so that the object centre is `distance` from the camera."""
    cam = T_world_cam[:3, 3]
    ray = T_world_centred[:3, 3] - cam
    return make_transform(T_world_centred[:3, :3], cam + ray * (distance / max(float(np.linalg.norm(ray)), 1e-12)))


def refine_pose(
    vertices: np.ndarray,
    faces: np.ndarray,
    T_world_centred: np.ndarray,
    views: list[ObservedView],
    params: RefineParams = RefineParams(),
    distance: float | None = None,
    closed: bool = False,
) -> tuple[np.ndarray, float, float]:
    """(refined pose, IoU before, IoU after): coordinate pattern search over rotation about the
    object centre and translation, halving the steps when no move improves.

    A known `distance` from the first view's camera to the object centre (the size cue) is held:
    every trial pose is moved back onto that sphere, so the search cannot trade size for depth.
    """
    def place(T: np.ndarray) -> np.ndarray:
        return T if distance is None else keep_distance(T, views[0].T_world_cam, distance)

    best_T = place(T_world_centred.copy())
    best = before = mean_iou(vertices, faces, best_T, views, closed)
    rot, trans = np.radians(params.rotation_step_deg), params.translation_step
    evaluations = 1
    for _ in range(params.levels):
        improved = True
        while improved and evaluations < params.max_evaluations:
            improved = False
            for axis in range(6):
                for sign in (1.0, -1.0):
                    delta = np.zeros(6)
                    delta[axis] = sign * (rot if axis < 3 else trans)
                    R = Rotation.from_rotvec(delta[:3]).as_matrix() @ best_T[:3, :3]
                    T = place(make_transform(R, best_T[:3, 3] + delta[3:]))
                    score = mean_iou(vertices, faces, T, views, closed)
                    evaluations += 1
                    if score > best + 1e-6:
                        best, best_T, improved = score, T, True
        rot, trans = rot / 2, trans / 2
    return best_T, before, best
