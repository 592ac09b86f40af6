"""Offline episodes without ROS: a virtual camera around a ground-truth object drives the Engine."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import (
    centred_from_own,
    invert_transform,
    make_transform,
    own_from_centred,
    random_rotation,
    rotation_angle_deg,
)
from ..objects.models import ObjectModel
from ..objects.scenes import SceneRenderer
from .engine import Engine, Result
from .nbv import Reachability, camera_pose


@dataclass
class Truth:
    """The ground truth of one episode."""

    model: ObjectModel
    T_world_centred: np.ndarray  # pose of the centred model frame in the world

    @property
    def T_world_obj(self) -> np.ndarray:
        """Pose of the object's own frame."""
        return own_from_centred(self.T_world_centred, self.model.centre)


def nearest_reachable(T_world_cam: np.ndarray, centre: np.ndarray, reachability: Reachability,
                      directions: np.ndarray | None) -> np.ndarray:
    """The pose looking at `centre` from the reachable direction (of `directions`) nearest to the
    request's, at the request's distance; the request's own direction when that is reachable."""
    d = T_world_cam[:3, 3] - centre
    dist = np.linalg.norm(d)
    d = d / dist
    if reachability.mask(d[None])[0] or directions is None:
        return camera_pose(centre, d, dist)
    ok = directions[reachability.mask(directions)]
    return camera_pose(centre, ok[np.argmax(ok @ d)], dist)


class VirtualCamera:
    """Renders the true object from requested camera poses; unreachable requests are moved to
    the nearest reachable direction (as an arm that stops short would), and the pose actually
    taken is returned with the image."""

    def __init__(self, truth: Truth, camera: CameraIntrinsics, reachability: Reachability, rng: np.random.Generator,
                 noise_sigma: float = 3.0, directions: np.ndarray | None = None,
                 depth_noise: float | None = None) -> None:
        """`depth_noise` (metres, sigma) None: no depth images; 0: exact depth."""
        self.truth = truth
        self.depth_noise = depth_noise
        self.camera = camera
        self.reachability = reachability
        self.rng = rng
        self.noise_sigma = noise_sigma
        self.renderer = SceneRenderer(camera)
        self.directions = directions

    def clamp(self, T_world_cam: np.ndarray) -> np.ndarray:
        """The reachable pose nearest to the request (same distance to the true centre)."""
        return nearest_reachable(T_world_cam, self.truth.T_world_centred[:3, 3], self.reachability, self.directions)

    def capture(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(image, T_world_cam actually used)."""
        image, _, T = self.capture_with_depth(T_world_cam)
        return image, T

    def capture_with_depth(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """(image, registered depth in metres or None, T_world_cam actually used)."""
        T = self.clamp(T_world_cam)
        T_cam_centred = invert_transform(T) @ self.truth.T_world_centred
        scene = self.renderer.render(self.truth.model, T_cam_centred, self.rng, self.noise_sigma)
        depth = None
        if self.depth_noise is not None and scene.depth is not None:
            depth = scene.depth.astype(np.float32)
            if self.depth_noise > 0:
                depth = np.where(depth > 0, depth + self.rng.normal(0.0, self.depth_noise, depth.shape), 0.0)
            depth = depth.astype(np.float32)
        return scene.image, depth, T


def random_truth(model: ObjectModel, rng: np.random.Generator) -> Truth:
    """The object centred at the world origin in a uniformly random orientation."""
    return Truth(model, make_transform(random_rotation(rng), np.zeros(3)))


def planned_episodes(models: list[ObjectModel], starts: np.ndarray, seed: int,
                     count: int) -> Iterator[tuple[Truth, np.ndarray, np.random.Generator]]:
    """(truth, start direction, the episode's own random stream) of each of `count` episodes.

    Episode i is a function of the seed and i alone: its object, orientation and start view come
    from one stream, and whatever it draws later (sensor noise, held-out views) from a stream of
    its own. So every planner gets the same episodes, however many random numbers each uses.
    """
    rng = np.random.default_rng(seed)
    for _ in range(count):
        truth = random_truth(models[int(rng.integers(len(models)))], rng)
        start = starts[int(rng.integers(len(starts)))]
        yield truth, start, np.random.default_rng(rng.integers(1 << 31))


def held_out_iou(truth: Truth, T_world_obj: np.ndarray, camera: CameraIntrinsics, rng: np.random.Generator,
                 views: int = 3, distance: float = 0.45) -> float:
    """Mean silhouette IoU of the estimated pose against the truth from random held-out viewpoints."""
    m = truth.model
    ious = []
    for _ in range(views):
        d = rng.normal(size=3)
        T_world_cam = camera_pose(truth.T_world_centred[:3, 3], d / np.linalg.norm(d), distance)
        T_cam_world = invert_transform(T_world_cam)
        a = m.silhouette_mesh.render(T_cam_world @ truth.T_world_centred, camera)
        b = m.silhouette_mesh.render(T_cam_world @ centred_from_own(T_world_obj, m.centre), camera)
        ious.append(a.iou(b))
    return float(np.mean(ious))


@dataclass
class EpisodeOutcome:
    """An episode's result judged against its ground truth."""

    result: Result
    truth_object: str
    correct_object: bool
    iou: float
    success: bool
    seconds: float
    position_error_mm: float | None = None  # model centre, estimate against truth
    add_s_mm: float | None = None  # mean distance of the true surface to the nearest estimated one

    @property
    def camera_path_m(self) -> float:
        """Travel of the optical centre from view to view, metres (straight lines between views)."""
        T = [s.T_world_cam for s in self.result.steps]
        return float(sum(np.linalg.norm(b[:3, 3] - a[:3, 3]) for a, b in zip(T, T[1:], strict=False)))

    @property
    def camera_rotation_deg(self) -> float:
        """Rotation of the camera from view to view, degrees."""
        T = [s.T_world_cam for s in self.result.steps]
        return float(sum(rotation_angle_deg(a[:3, :3], b[:3, :3]) for a, b in zip(T, T[1:], strict=False)))

    def to_json(self) -> dict:
        """JSON-ready summary line."""
        steps = self.result.steps
        return {
            "truth": self.truth_object,
            "object": self.result.object,
            "correct_object": self.correct_object,
            "held_out_iou": round(self.iou, 4),
            "success": self.success,
            "position_error_mm": None if self.position_error_mm is None else round(self.position_error_mm, 3),
            "add_s_mm": None if self.add_s_mm is None else round(self.add_s_mm, 3),
            "refinement": self.result.refinement,
            "views": self.result.views,
            "camera_path_m": round(self.camera_path_m, 4),
            "camera_rotation_deg": round(self.camera_rotation_deg, 2),
            "stop_reason": self.result.stop_reason,
            "first_view": None if not steps else np.round(steps[0].T_world_cam, 6).tolist(),  # T_world_cam
            "planning_ms": [s.timings_ms.get("planning", 0.0) for s in steps],
            "step_ms": [s.timings_ms["total"] for s in steps],
            "episode_s": round(self.seconds, 3),
        }


def run_episode(engine: Engine, vcam: VirtualCamera, start_direction: np.ndarray, rng: np.random.Generator,
                iou_threshold: float = 0.9) -> EpisodeOutcome:
    """Run one episode from a start direction until a stop rule fires."""
    t0 = time.perf_counter()
    engine.reset()
    truth = vcam.truth
    engine.set_truth(truth.model.name, truth.T_world_centred)  # read by the oracle planner only
    T = camera_pose(truth.T_world_centred[:3, 3], start_direction, engine.reachability.distance)
    while True:
        image, depth, T_taken = vcam.capture_with_depth(T)
        engine.observe(image, vcam.camera, T_taken, depth=depth)
        T = engine.next_view()
        if T is None:
            break
    result = engine.result()
    correct = result.object == truth.model.name
    iou = held_out_iou(truth, result.T_world_obj, vcam.camera, rng) if correct else 0.0
    errors = pose_errors_mm(truth, result.T_world_obj) if correct else (None, None)
    return EpisodeOutcome(result, truth.model.name, correct, iou, correct and iou >= iou_threshold,
                          time.perf_counter() - t0, *errors)


def pose_errors_mm(truth: Truth, T_world_obj: np.ndarray) -> tuple[float, float]:
    """(centre position error, ADD-S) in millimetres of an estimated pose of the true object:
    ADD-S is the mean distance from each true surface point to the nearest estimated one, which
    a symmetric object's equivalent poses do not inflate."""
    m = truth.model
    est_centred = centred_from_own(T_world_obj, m.centre)
    position = float(np.linalg.norm(est_centred[:3, 3] - truth.T_world_centred[:3, 3]))
    V = m.vertices[:: max(1, len(m.vertices) // 2000)]
    true_pts = V @ truth.T_world_centred[:3, :3].T + truth.T_world_centred[:3, 3]
    est_pts = V @ est_centred[:3, :3].T + est_centred[:3, 3]
    add_s = float(cKDTree(est_pts).query(true_pts)[0].mean())
    return position * 1e3, add_s * 1e3


def summarise_episodes(outcomes: list[EpisodeOutcome], planner: str) -> dict:
    """Figures of a set of episodes (the final line of `simulate`)."""
    views = np.array([o.result.views for o in outcomes])
    planning = [s.timings_ms["planning"] for o in outcomes for s in o.result.steps if s.plan is not None]
    step_ms = [s.timings_ms["total"] for o in outcomes for s in o.result.steps]
    reasons: dict[str, int] = {}
    for o in outcomes:
        reasons[str(o.result.stop_reason)] = reasons.get(str(o.result.stop_reason), 0) + 1
    return {
        "planner": planner,
        "trials": len(outcomes),
        "success_rate": float(np.mean([o.success for o in outcomes])),
        "object_rate": float(np.mean([o.correct_object for o in outcomes])),
        "mean_views": float(views.mean()),
        "p95_views": float(np.percentile(views, 95)),
        "moves_mean": float((views - 1).mean()),
        "camera_path_m_mean": float(np.mean([o.camera_path_m for o in outcomes])),
        "camera_rotation_deg_mean": float(np.mean([o.camera_rotation_deg for o in outcomes])),
        "multi_view_share": float((views > 1).mean()),
        # Episodes whose first view left object or pose open (the rest only took a confirming view).
        "ambiguous_first_view_share": float(np.mean([
            len(o.result.steps) > 1 and not (o.result.steps[0].plan is not None and o.result.steps[0].plan.confirming)
            for o in outcomes])),
        "mean_planning_ms": float(np.mean(planning)) if planning else 0.0,
        "mean_step_ms": float(np.mean(step_ms)),
        "planning_share": float(np.sum(planning) / max(np.sum(step_ms), 1e-9)),
        "median_held_out_iou": float(np.median([o.iou for o in outcomes])),
        "median_position_error_mm": _median([o.position_error_mm for o in outcomes]),
        "median_add_s_mm": _median([o.add_s_mm for o in outcomes]),
        "stop_reasons": reasons,
    }


def _median(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return float(np.median(known)) if known else None
