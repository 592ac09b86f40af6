"""Final pose refinement: a local 6-DoF pattern search that maximises the silhouette overlap of
the model with every view seen in the episode. The database's viewpoints are discrete (about
12 degrees apart at 320 views); this closes the gap where the mesh is at hand."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import invert_transform, make_transform
from ..objects.silhouette_mesh import SilhouetteMesh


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

    mask: np.ndarray  # (H, W) bool
    camera: CameraIntrinsics
    T_world_cam: np.ndarray

    def __post_init__(self) -> None:
        self.mask = np.asarray(self.mask, dtype=bool)
        self.area = int(np.count_nonzero(self.mask))
        self.T_cam_world = invert_transform(self.T_world_cam)


def mean_iou(mesh: SilhouetteMesh, T_world_centred: np.ndarray, views: list[ObservedView]) -> float:
    """Mean IoU of the mesh's silhouette at a pose with the observed silhouettes."""
    total = 0.0
    for v in views:
        total += mesh.render(v.T_cam_world @ T_world_centred, v.camera).iou(v.mask, v.area)
    return total / max(len(views), 1)


def keep_distance(T_world_centred: np.ndarray, T_world_cam: np.ndarray, distance: float) -> np.ndarray:
    """The pose moved along its viewing ray so that the object centre is `distance` from the camera."""
    cam = T_world_cam[:3, 3]
    ray = T_world_centred[:3, 3] - cam
    return make_transform(T_world_centred[:3, :3], cam + ray * (distance / max(float(np.linalg.norm(ray)), 1e-12)))


def refine_pose(
    mesh: SilhouetteMesh,
    T_world_centred: np.ndarray,
    views: list[ObservedView],
    params: RefineParams = RefineParams(),
    distance: float | None = None,
) -> tuple[np.ndarray, float, float]:
    """(refined pose, IoU before, IoU after): coordinate pattern search over rotation about the
    object centre and translation, halving the steps when no move improves. The search renders
    `mesh.search_mesh`; both overlaps returned are the full mesh's.

    A known `distance` from the first view's camera to the object centre (the size cue) is held:
    every trial pose is moved back onto that sphere, so the search cannot trade size for depth.
    """
    def place(T: np.ndarray) -> np.ndarray:
        return T if distance is None else keep_distance(T, views[0].T_world_cam, distance)

    def move(T: np.ndarray, k: int, shrink: float) -> np.ndarray:
        delta = np.zeros(6)
        delta[k // 2] = (1.0 if k % 2 == 0 else -1.0) * shrink * (rot if k < 6 else params.translation_step)
        R = Rotation.from_rotvec(delta[:3]).as_matrix() @ T[:3, :3]
        return place(make_transform(R, T[:3, 3] + delta[3:]))

    rot = np.radians(params.rotation_step_deg)
    start = place(T_world_centred.copy())
    search = mesh.search_mesh
    before = mean_iou(search, start, views)
    best_T, best = pattern_search(start, before, 12, move, lambda T: mean_iou(search, T, views),
                                  params.levels, params.max_evaluations - 1)
    if search is mesh:
        return best_T, before, best
    # The search ran on the decimated copy; the full mesh's overlaps decide, and the start stays
    # where the copy's optimum is no better on the full mesh.
    before, best = mean_iou(mesh, start, views), mean_iou(mesh, best_T, views)
    return (best_T, before, best) if best >= before else (start, before, before)


def pattern_search(
    start: np.ndarray,
    start_score: float,
    n_moves: int,
    move: Callable[[np.ndarray, int, float], np.ndarray],
    score: Callable[[np.ndarray], float],
    levels: int,
    max_trials: int,
) -> tuple[np.ndarray, float]:
    """(best point, its score) of a step-halving pattern search that maximises `score`.

    `move(x, k, shrink)` is the k-th of `n_moves` trial points around x at the first step times
    `shrink`. Every improving trial is taken at once; a sweep that improves nothing halves the
    step, `levels` times. The search never scores more than `max_trials` trials: a budget that
    makes its cost, and so its result, independent of the machine's speed.
    """
    best_x, best = start, start_score
    trials = 0
    for level in range(levels):
        shrink = 0.5**level
        improved = True
        while improved:
            improved = False
            for k in range(n_moves):
                if trials >= max_trials:
                    return best_x, best
                x = move(best_x, k, shrink)
                value = score(x)
                trials += 1
                if value > best + 1e-6:
                    best, best_x, improved = value, x, True
    return best_x, best
