"""Silhouette verification of one view: when the candidate set holds several objects, the
leading ones' meshes are fitted to the segmented silhouette, and the object whose fitted
silhouette overlaps the scene best ranks first.

Descriptor costs compare the scene with discrete database views, so the true object can lose to
a look-alike whose stored view happens to lie closer to the unseen viewpoint. A continuous pose
fit on the mesh removes that discretisation. Successive halving bounds the cost: every leading
object gets coarse fits from each of its distinct candidate poses (symmetric copies of one pose
count once), the best counts, and only the finalists get the fine 6-DoF steps.

The coarse fit searches rotation alone, and every trial rotation gets the translation whose
silhouette has the observed area and centroid. In one view, tilt and depth trade off (an
elongated object tilted a few degrees more and brought closer casts a silhouette of the same
size), so a search that moves them one at a time stalls in that valley; slaving the translation
to the moments takes the valley out of the search. A silhouette cut by the image border has the
moments of its visible part only, so it gets the 6-DoF search from the start instead.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import centred_from_own, make_transform, own_from_centred
from ..objects.models import ObjectModel
from ..objects.render import Silhouette
from .refine import ObservedView, RefineParams, keep_distance, pattern_search, refine_pose

# A fit allotted fewer renders than this is not started: its start's overlap stands for it.
MIN_FIT_RENDERS = 8


@dataclass(frozen=True)
class VerifyParams:
    """Which objects are fitted, and how hard."""

    enabled: bool = True  # only takes effect where the meshes are at hand
    # Verify when the runner-up object's cost is within this factor of the best one's. Sets that
    # hold a second object only through the recognizer's absolute floor are clear-cut already.
    cost_ratio: float = 2.5
    objects: int = 5  # leading objects of the candidate set that get a coarse fit
    starts_per_object: int = 4  # of each object's leading distinct candidate poses ...
    # ... the best-overlapping ones start coarse fits, and the best fit counts. All of them by
    # default: a start's overlap says little about where its fit ends (two starts at IoU 0.913
    # and 0.916 ended at 0.993 and 0.929).
    fits_per_object: int = 4
    finalists: int = 2  # objects whose coarse fits are carried on to the fine steps
    rotation_step_deg: float = 8.0  # first step; each level halves it
    # First translation step of a 6-DoF search that starts at the coarse level, as a fraction of
    # the object's bounding radius; halved with the rotation step, so the fine steps start at
    # translation_step * 0.5**coarse_levels.
    translation_step: float = 0.05
    coarse_levels: int = 3
    fine_levels: int = 2
    # Silhouette renders per fit and stage, never exceeded (a coarse trial takes two, a 6-DoF
    # trial one).
    max_evaluations: int = 150
    # Silhouette renders of one verified view in all, never exceeded: starts, coarse fits and
    # fine steps share them (see `RenderBudget`). A count, not a time, so that a result does not
    # depend on the machine.
    max_renders: int = 1500
    tie_iou: float = 0.002  # another object's fit must overlap better than the descriptors' choice by more
    distinct_deg: float = 20.0  # starting poses of one object differ by at least this rotation
    full_search: bool = True  # the candidates of a verified view come from a search of the whole database

    def __post_init__(self) -> None:
        counts = ("objects", "starts_per_object", "fits_per_object", "finalists", "coarse_levels", "max_evaluations")
        for name in counts:
            if getattr(self, name) < 1:
                raise ConfigError(f"recognizer.verify.{name} must be >= 1, got {getattr(self, name)}")
        if self.max_renders < MIN_FIT_RENDERS:
            raise ConfigError(f"recognizer.verify.max_renders must be >= {MIN_FIT_RENDERS}, got {self.max_renders}")
        if self.fine_levels < 0:
            raise ConfigError(f"recognizer.verify.fine_levels must be >= 0, got {self.fine_levels}")
        if not 0 <= self.tie_iou < 1:
            raise ConfigError(f"recognizer.verify.tie_iou must be in [0, 1), got {self.tie_iou}")
        if not 0 <= self.distinct_deg <= 180:
            raise ConfigError(f"recognizer.verify.distinct_deg must be in [0, 180], got {self.distinct_deg}")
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


def touches_border(mask: np.ndarray) -> bool:
    """True when a mask reaches the outermost rows or columns of the image."""
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def silhouette_moments(mask: np.ndarray) -> tuple[float, np.ndarray]:
    """Area (pixels) and centroid (u, v) of a binary mask."""
    if mask.dtype == bool:
        mask = mask.view(np.uint8)
    elif mask.dtype != np.uint8:
        mask = (mask != 0).astype(np.uint8)  # boundingRect takes 8-bit images only
    # Moments of the bounding box alone: OpenCV's moments cost ten times its bounding box over a
    # whole frame.
    x, y, w, h = cv2.boundingRect(mask)
    return Silhouette(mask.shape, y, x, mask[y : y + h, x : x + w] != 0).moments()


# Trial rotations of the coarse search, about camera axes: the three axes both ways, and the two
# diagonals of the image plane both ways. Along the axes alone the search stalled where the
# silhouette improves only under a tilt about a diagonal (a flat bar lying across the image): each
# axis move alone also turns the outline in the image (docs/design.md has the cases).
_DIAGONAL = np.sqrt(0.5)
ROTATION_MOVES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1],
                           [_DIAGONAL, _DIAGONAL, 0], [-_DIAGONAL, -_DIAGONAL, 0],
                           [_DIAGONAL, -_DIAGONAL, 0], [-_DIAGONAL, _DIAGONAL, 0]])


# Two starts are one start when their silhouettes agree here and after a quarter turn about the
# camera's x and y axes: a pose and its symmetric copy (the toy cylinder turned 180 degrees about
# its axis) cast the same silhouette from every side, a depth-reversed twin only from this one.
# Without this, symmetric copies of one wrong pose can take every start.
PROBE_TURNS = np.stack([np.eye(3), *Rotation.from_rotvec([[np.pi / 2, 0, 0], [0, np.pi / 2, 0]]).as_matrix()])
SAME_START_IOU = 0.998


class MomentMatchedFit:
    """Rotation search of one mesh against one observed silhouette, the translation slaved to the
    silhouette's area and centroid (or its centroid alone at a known distance)."""

    def __init__(self, model: ObjectModel, observed: np.ndarray, camera: CameraIntrinsics,
                 distance: float | None = None, cut_by_border: bool = False) -> None:
        """`cut_by_border`: the camera's own image cut the silhouette (undistortion can move the
        cut edge off the border of the observed mask)."""
        self.model, self.camera, self.distance = model, camera, distance
        self.observed = np.asarray(observed, dtype=bool)
        self.area, self.centroid = silhouette_moments(self.observed)
        self.observed_area = int(self.area)
        # Moments of a silhouette cut by the border (or of none) say nothing about the pose.
        self.usable = self.area > 0 and not cut_by_border and not touches_border(observed)
        self.renders = 0  # since the last search began
        self.total_renders = 0

    def silhouette(self, T_cam_centred: np.ndarray) -> Silhouette:
        """The mesh's silhouette at a pose (its search copy's; counted)."""
        self.renders += 1
        self.total_renders += 1
        return self.model.silhouette_mesh.search_mesh.render(T_cam_centred, self.camera)

    def matched(self, T_cam_centred: np.ndarray, rendered: Silhouette | None = None) -> np.ndarray:
        """The pose moved so that its silhouette's centroid (and area, unless the distance is
        known) is the observed one's, to first order: depth scales as the root of the area. Where
        the moments are unusable, only a known distance is imposed. `rendered`: the silhouette
        at T_cam_centred, when the caller has it already."""
        held = T_cam_centred if self.distance is None else keep_distance(T_cam_centred, np.eye(4), self.distance)
        if not self.usable:
            return held
        rendered = rendered if rendered is not None else self.silhouette(T_cam_centred)
        area, centroid = rendered.moments()
        if area == 0 or rendered.touches_border():
            return held
        cam, t = self.camera, T_cam_centred[:3, 3]
        u, v = cam.project(t[None])[0] + (self.centroid - centroid)
        ray = np.array([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0])
        depth = self.distance if self.distance is not None else np.linalg.norm(t) * np.sqrt(area / self.area)
        return make_transform(T_cam_centred[:3, :3], ray * (depth / np.linalg.norm(ray)))

    def probe_silhouettes(self, T_cam_centred: np.ndarray) -> list[Silhouette]:
        """Silhouettes of a pose as seen here and turned by each of PROBE_TURNS about its centre."""
        R, t = T_cam_centred[:3, :3], T_cam_centred[:3, 3]
        return [self.silhouette(make_transform(P @ R, t)) for P in PROBE_TURNS]

    def iou(self, T_cam_centred: np.ndarray) -> float:
        """Overlap of the silhouette at a pose with the observed one."""
        return self.silhouette(T_cam_centred).iou(self.observed, self.observed_area)

    def search(self, T_cam_centred: np.ndarray, rotation_step_deg: float, levels: int,
               max_renders: int) -> tuple[np.ndarray, float]:
        """(pose, IoU) after a pattern search over rotation about the object centre, each trial
        with its matched translation; the step halves when no move improves, and the search stops
        when it has rendered `max_renders` silhouettes."""
        self.renders = 0
        start = self.matched(T_cam_centred)
        start_iou = self.iou(start)
        step = np.radians(rotation_step_deg)

        def move(T: np.ndarray, k: int, shrink: float) -> np.ndarray:
            R = Rotation.from_rotvec(step * shrink * ROTATION_MOVES[k]).as_matrix() @ T[:3, :3]
            return self.matched(make_transform(R, T[:3, 3]))

        # A trial renders twice: once to match the moments, once to score.
        return pattern_search(start, start_iou, len(ROTATION_MOVES), move, self.iou, levels,
                              (max_renders - self.renders) // 2)


def distinct_poses(poses: list[np.ndarray], count: int, min_angle_deg: float,
                   same: Callable[[int, int], bool] | None = None) -> list[int]:
    """Indices of up to `count` poses, best first, each at least `min_angle_deg` in rotation from
    those before it, and not `same(earlier, later)` as any of them. The leading candidates of an
    object are often one pose seen from neighbouring views, while a single silhouette also fits
    its depth-reversed twin (tilted towards the camera instead of away), and only distinct starts
    reach both."""
    picked: list[int] = []
    cos_limit = np.cos(np.radians(min_angle_deg))
    for k, T in enumerate(poses):
        # The rotation test first, against every pick: `same` may cost renders.
        if all(min((np.trace(poses[j][:3, :3].T @ T[:3, :3]) - 1.0) / 2.0, 1.0) <= cos_limit for j in picked) \
                and not (same and any(same(j, k) for j in picked)):
            picked.append(k)
            if len(picked) == count:
                break
    return picked


def distinct_starts(search: MomentMatchedFit, poses: list[np.ndarray], params: VerifyParams,
                    count: int | None = None, max_renders: int | None = None) -> tuple[list[int], list[np.ndarray]]:
    """Which of an object's candidate poses T_cam_obj start fits, and those starts (centred frame),
    moved onto the observed moments, where the fit will hold them.

    Starts are distinct poses (`distinct_poses`) whose silhouettes also differ, here or after
    PROBE_TURNS, from those of every earlier start. The probes put every rotation at the first
    start's translation: symmetric copies can arrive with translations a few mm apart, which
    would part silhouettes that the rotations alone make equal. At most `count` starts
    (default `params.starts_per_object`); a pose whose test would take the renders past
    `max_renders` is not taken.
    """
    start = cache(lambda k: search.matched(centred_from_own(poses[k], search.model.centre)))
    probes = cache(lambda k: search.probe_silhouettes(make_transform(start(k)[:3, :3], start(0)[:3, 3])))

    def same(a: int, b: int) -> bool:
        if max_renders is not None and search.total_renders + 2 * (1 + len(PROBE_TURNS)) > max_renders:
            return True  # no renders left to tell them apart
        return all(x.iou(y) >= SAME_START_IOU for x, y in zip(probes(a), probes(b), strict=True))

    picked = distinct_poses(poses, params.starts_per_object if count is None else count, params.distinct_deg, same)
    return picked, [start(k) for k in picked]


class RenderBudget:
    """The silhouette renders a verification may still make, shared out evenly and in order."""

    def __init__(self, renders: int) -> None:
        self.left = renders

    def allot(self, shares: int, cap: int) -> int:
        """An even share of what is left among `shares` consumers still to come, at most `cap`."""
        return max(0, min(cap, self.left // max(shares, 1)))

    def spend(self, renders: int) -> None:
        """Count renders made."""
        self.left -= renders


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
    cut = touches_border(mask)

    def six_dof(m: ObjectModel, T: np.ndarray, first_level: int, levels: int, renders: int) -> tuple[np.ndarray, float]:
        shrink = 0.5**first_level
        steps = RefineParams(params.rotation_step_deg * shrink, params.translation_step * m.radius * shrink,
                             levels, renders)
        T, _, iou = refine_pose(m.silhouette_mesh, T, views, steps, distance)
        return T, iou

    # The fine steps keep a quarter of the budget; what the coarse stage leaves over is theirs too.
    fine_reserve = min(params.finalists * params.max_evaluations, params.max_renders // 4) if params.fine_levels else 0
    budget = RenderBudget(params.max_renders - fine_reserve)
    coarse: list[Fit] = []  # T_cam_obj holds the centred frame until the end
    leading = candidates[: params.objects]
    per_start = 2 + len(PROBE_TURNS)  # its moments, its probes, its overlap
    for position, (index, poses) in enumerate(leading):
        affordable = (budget.left - MIN_FIT_RENDERS) // per_start
        if position > 0 and affordable < 1:
            break  # the objects not reached follow the fitted ones in the descriptors' order
        m = models[index]
        search = MomentMatchedFit(m, views[0].mask, camera, distance, cut)
        count = max(1, min(params.starts_per_object, affordable))
        picked, starts = distinct_starts(search, poses, params, count, max(budget.left - MIN_FIT_RENDERS - count, 2))
        overlap = [search.iou(T) for T in starts]
        budget.spend(search.total_renders)
        tries = []
        order = np.argsort(overlap)[::-1][: params.fits_per_object]
        for n, k in enumerate(order):
            later = len(order) - n + params.fits_per_object * (len(leading) - position - 1)
            renders = budget.allot(later, params.max_evaluations)
            if renders < MIN_FIT_RENDERS:
                T, iou = starts[k], overlap[k]
            elif search.usable:
                T, iou = search.search(starts[k], params.rotation_step_deg, params.coarse_levels, renders)
                budget.spend(search.renders)
            else:
                T, iou = six_dof(m, starts[k], 0, params.coarse_levels, renders)
                budget.spend(renders)
            tries.append(Fit(index, picked[k], iou, T))
        coarse.append(max(tries, key=lambda f: f.iou))
    coarse.sort(key=lambda f: -f.iou)
    finalists = coarse[: params.finalists] if params.fine_levels else []
    fine_budget = RenderBudget(fine_reserve + max(budget.left, 0))
    fitted, unrefined = [], coarse[len(finalists):]
    for n, fit in enumerate(finalists):
        renders = fine_budget.allot(len(finalists) - n, params.max_evaluations)
        if renders < MIN_FIT_RENDERS:
            unrefined.append(fit)
            continue
        T, iou = six_dof(models[fit.object_index], fit.T_cam_obj, params.coarse_levels, params.fine_levels, renders)
        fine_budget.spend(renders)
        fitted.append(Fit(fit.object_index, fit.start, iou, T))  # the full mesh's overlap (refine_pose)
    for f in unrefined:
        # The coarse searches rendered the decimated copy of a large mesh; the full mesh's overlap ranks.
        mesh = models[f.object_index].silhouette_mesh
        if mesh.search_mesh is not mesh:
            f.iou = mesh.render(f.T_cam_obj, camera).iou(views[0].mask, views[0].area)
    ranked = sorted(fitted + unrefined, key=lambda f: -f.iou)
    leader = next(k for k, f in enumerate(ranked) if f.object_index == candidates[0][0])
    if ranked[leader].iou >= ranked[0].iou - params.tie_iou:
        # A fit only a hair better is a tie (cube and box seen end-on), and ties keep the descriptors' choice.
        ranked.insert(0, ranked.pop(leader))
    for f in ranked:
        f.T_cam_obj = own_from_centred(f.T_cam_obj, models[f.object_index].centre)
    return ranked
