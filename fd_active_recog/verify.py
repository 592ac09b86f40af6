"""Silhouette verification of one view: when the candidate set holds several objects, the
leading ones are fitted to the segmented silhouette in 6-DoF with their meshes, and the object
whose fitted silhouette overlaps the scene best ranks first.

Descriptor costs compare the scene with discrete database views, so the true object can lose to
a look-alike whose stored view happens to lie closer to the unseen viewpoint. A continuous pose
fit on the mesh removes that discretisation. Successive halving bounds the cost: every leading
object gets a coarse fit from its best candidate pose, and only the finalists get the fine steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .camera import CameraIntrinsics
from .errors import ConfigError
from .geometry import make_transform
from .models import ObjectModel
from .refine import ObservedView, RefineParams, keep_distance, mean_iou, refine_pose


@dataclass(frozen=True)
class VerifyParams:
    """Which objects are fitted, and how hard."""

    enabled: bool = True  # only takes effect where the meshes are at hand
    # Verify when the runner-up object's cost is within this factor of the best one's. Sets that
    # hold a second object only through the recognizer's absolute floor are clear-cut already.
    cost_ratio: float = 2.5
    objects: int = 5  # leading objects of the candidate set that get a coarse fit
    starts_per_object: int = 4  # of each object's leading candidate poses ...
    fits_per_object: int = 1  # ... the best-overlapping ones start coarse fits; the best fit counts
    finalists: int = 2  # objects whose coarse fits are carried on to the fine steps
    rotation_step_deg: float = 8.0  # first step; each level halves it
    translation_step: float = 0.05  # first step, as a fraction of the object's bounding radius
    coarse_levels: int = 3
    fine_levels: int = 2
    max_evaluations: int = 150  # silhouette renders per object and stage
    tie_iou: float = 0.002  # another object's fit must overlap better than the descriptors' choice by more

    def __post_init__(self) -> None:
        counts = ("objects", "starts_per_object", "fits_per_object", "finalists", "coarse_levels", "max_evaluations")
        for name in counts:
            if getattr(self, name) < 1:
                raise ConfigError(f"recognizer.verify.{name} must be >= 1, got {getattr(self, name)}")
        if self.fine_levels < 0:
            raise ConfigError(f"recognizer.verify.fine_levels must be >= 0, got {self.fine_levels}")
        if not 0 <= self.tie_iou < 1:
            raise ConfigError(f"recognizer.verify.tie_iou must be in [0, 1), got {self.tie_iou}")
        if self.cost_ratio < 1:
            raise ConfigError(f"recognizer.verify.cost_ratio must be >= 1, got {self.cost_ratio}")
        if not (self.rotation_step_deg > 0 and self.translation_step > 0):
            raise ConfigError("recognizer.verify: the first rotation and translation steps must be > 0")


@dataclass
class Fit:
    """One object's silhouette fit: overlap with the scene and the fitted pose."""

    object_index: int
    start: int  # which of the object's candidate poses the fit started from
    iou: float
    T_cam_obj: np.ndarray  # the object's own frame in the camera optical frame


def undistorted_mask(mask: np.ndarray, camera: CameraIntrinsics) -> np.ndarray:
    """The mask as a pinhole camera with the same K would see it (silhouettes are rendered so)."""
    if not camera.has_distortion:
        return mask.astype(bool)
    flat = cv2.undistort(mask.astype(np.uint8), camera.K, np.asarray(camera.distortion))
    return flat > 0


def fit_objects(
    candidates: list[tuple[int, list[np.ndarray]]],
    mask: np.ndarray,
    camera: CameraIntrinsics,
    models: list[ObjectModel | None],
    distance: float | None = None,
    params: VerifyParams = VerifyParams(),
) -> list[Fit]:
    """Fits of the leading objects, best overlap first; a fit better than the descriptors' leader's
    by no more than `tie_iou` is a tie, and the leader stays first.

    `candidates` lists (object index, its candidate poses T_cam_obj best first) in the order the
    descriptors ranked them; the leading ones must have meshes in `models`. A known `distance` to
    the object centre is held during the fits.
    """
    views = [ObservedView(undistorted_mask(mask, camera), camera, np.eye(4))]

    def place(T_centred: np.ndarray) -> np.ndarray:
        return T_centred if distance is None else keep_distance(T_centred, np.eye(4), distance)

    def stage(fit: Fit, first_level: int, levels: int) -> Fit:
        m, shrink = models[fit.object_index], 0.5**first_level
        steps = RefineParams(params.rotation_step_deg * shrink, params.translation_step * m.radius * shrink, levels,
                             params.max_evaluations)
        T, _, iou = refine_pose(m.vertices, m.faces, fit.T_cam_obj, views, steps, distance, m.closed)
        return Fit(fit.object_index, fit.start, iou, T)

    coarse: list[Fit] = []  # T_cam_obj holds the centred frame until the end
    for index, poses in candidates[: params.objects]:
        m = models[index]
        # Starts are judged where the fit will hold them: at the known distance, if there is one.
        starts = [place(T @ make_transform(np.eye(3), m.centre)) for T in poses[: params.starts_per_object]]
        overlap = [mean_iou(m.vertices, m.faces, T, views, m.closed) for T in starts]
        tries = [stage(Fit(index, int(k), overlap[k], starts[k]), 0, params.coarse_levels)
                 for k in np.argsort(overlap)[::-1][: params.fits_per_object]]
        coarse.append(max(tries, key=lambda f: f.iou))
    coarse.sort(key=lambda f: -f.iou)
    finalists = coarse[: params.finalists] if params.fine_levels else []
    fitted = [stage(f, params.coarse_levels, params.fine_levels) for f in finalists]
    ranked = sorted(fitted + coarse[len(finalists):], key=lambda f: -f.iou)
    leader = next(k for k, f in enumerate(ranked) if f.object_index == candidates[0][0])
    if ranked[leader].iou >= ranked[0].iou - params.tie_iou:
        # A fit only a hair better is a tie (cube and box seen end-on), and ties keep the descriptors' choice.
        ranked.insert(0, ranked.pop(leader))
    for f in ranked:
        f.T_cam_obj = f.T_cam_obj @ make_transform(np.eye(3), -models[f.object_index].centre)
    return ranked
