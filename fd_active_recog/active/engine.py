"""One active-recognition episode (A.3): observe, update hypotheses, stop or plan the next view.

The recognizer node, `fd-active-recog simulate` and bag replay all drive this class; they
differ only in where images come from and where the requested camera poses go.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import make_transform, own_from_centred
from ..objects.models import ObjectModel
from ..timing import Timer
from .cue import Catalogue, Cue, Hypothesis, Proposal, SegmentationCheck, View
from .hypotheses import HypothesisParams, HypothesisTracker
from .nbv import Plan, Planner, PlannerKind, PlannerParams, Reachability, camera_pose
from .stop_reasons import SETTLING, StopReason


@dataclass(frozen=True)
class EpisodeParams:
    """Stop rules and the cue-independent pieces of an episode (see pipeline.ActiveParams for the file)."""

    max_views: int = 6
    min_views: int = 2  # a settled answer is confirmed from another view first (max_views still rules)
    confidence_margin: float = 6.0  # best class ahead of the next by this much cost: stop
    planner: PlannerParams = field(default_factory=PlannerParams)
    hypotheses: HypothesisParams = field(default_factory=HypothesisParams)
    reachability: Reachability = field(default_factory=Reachability)
    segmentation_check: SegmentationCheck = field(default_factory=SegmentationCheck)

    def __post_init__(self) -> None:
        if self.max_views < 1:
            raise ConfigError(f"max_views must be >= 1, got {self.max_views}")
        if self.min_views < 1:
            raise ConfigError(f"min_views must be >= 1, got {self.min_views}")
        if self.confidence_margin <= 0:
            raise ConfigError("confidence_margin must be positive")


@dataclass
class Step:
    """Record of one view: what was seen, what is left, what comes next. Serialises to JSON."""

    index: int
    T_world_cam: np.ndarray
    flags: dict
    single_view_objects: list[str]
    hypotheses: list[dict]
    classes: list[dict]
    plan: Plan | None
    next_view: np.ndarray | None
    stop_reason: StopReason | None
    timings_ms: dict
    refused: list[np.ndarray] = field(default_factory=list)  # requested directions the arm did not take

    def to_json(self) -> dict:
        """JSON-ready mapping (the same object the ROS node publishes)."""
        return {
            "index": self.index,
            "T_world_cam": self.T_world_cam.tolist(),
            "flags": self.flags,
            "single_view_objects": self.single_view_objects,
            "hypotheses": self.hypotheses,
            "classes": self.classes,
            "plan": None if self.plan is None else self.plan.to_json(),
            "next_view": None if self.next_view is None else self.next_view.tolist(),
            "stop_reason": self.stop_reason,
            "refused_views": [d.tolist() for d in self.refused],
            "timings_ms": self.timings_ms,
        }


@dataclass
class Result:
    """Outcome of an episode."""

    object: str | None
    score: float | None
    T_world_obj: np.ndarray | None
    stop_reason: StopReason | None
    steps: list[Step]
    success: bool  # one class left, a clear margin, or only poses of one object no view separates
    refinement: dict | None = None  # silhouette IoU on the seen views before and after refinement

    @property
    def views(self) -> int:
        """Views used."""
        return len(self.steps)

    def to_json(self) -> dict:
        """JSON-ready mapping."""
        return {
            "object": self.object,
            "score": self.score,
            "object_pose": None if self.T_world_obj is None else {"matrix": self.T_world_obj.tolist()},
            "success": self.success,
            "stop_reason": self.stop_reason,
            "views": self.views,
            "refinement": self.refinement,
            "steps": [s.to_json() for s in self.steps],
        }


class Engine:
    """Owns one episode at a time: `observe`, `next_view`, `result`; `reset` starts another."""

    def __init__(
        self,
        catalogue: Catalogue,
        cues: Sequence[Cue],
        params: EpisodeParams = EpisodeParams(),
        planner: str = PlannerKind.NBV,
        seed: int = 0,
        models: list[ObjectModel | None] | None = None,
    ):
        """`cues` in order of precedence: the first one's flags and objects describe each view."""
        if not cues:
            raise ConfigError("an engine needs at least one cue")
        self.catalogue = catalogue
        self.cues = list(cues)
        self.models = models  # meshes in catalogue order (None where missing), for the final pose refinement
        for m in models or []:
            if m is not None:
                m.prepare_renders()
        self.params = params
        self.sphere = catalogue.sphere
        self.planner_kind = planner
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Forget the current episode."""
        self.reachability = Reachability(**{**self.params.reachability.__dict__, "blocked": []})
        self.planner = Planner(self.planner_kind, self.sphere, self.reachability, self.params.planner, self.seed)
        self.tracker = HypothesisTracker(self.catalogue, self.cues, self.params.hypotheses)
        self.steps: list[Step] = []
        self.visited: list[np.ndarray] = []
        self.requested: np.ndarray | None = None
        self._next: np.ndarray | None = None
        self.stop_reason: StopReason | None = None
        self.seen: list[tuple[View, Proposal]] = []  # the views some cue could use, with the first cue's proposal
        self._result: Result | None = None

    def set_truth(self, object_name: str, T_world_centred: np.ndarray) -> None:
        """The episode's ground truth, for the oracle planner (offline episodes only; after `reset`)."""
        names = list(self.catalogue.object_names)
        if object_name not in names:
            raise ConfigError(f"the true object {object_name!r} is not in the database")
        self.planner.set_truth(Hypothesis(names.index(object_name), object_name, T_world_centred[:3, :3].copy(),
                                          T_world_centred[:3, 3].copy()))

    @property
    def done(self) -> bool:
        """True once a stop rule has fired."""
        return self.stop_reason is not None

    def centre_estimate(self) -> np.ndarray | None:
        """World position of the object centre according to the best hypothesis."""
        return self.tracker.hypotheses[0].centre_world if self.tracker.hypotheses else None

    def observe(
        self, image: np.ndarray, camera: CameraIntrinsics, T_world_cam: np.ndarray, distance: float | None = None,
        depth: np.ndarray | None = None,
    ) -> Step:
        """Take one view (with the camera pose it was really taken from, and its registered depth
        image when there is one) and plan the next."""
        if self.done:
            raise ConfigError(f"episode already finished ({self.stop_reason}); call reset() first")
        timer = Timer()
        view = View(image, camera, T_world_cam, distance, depth)
        proposals = propose_all(self.cues, view)
        timer.lap("recognize")
        k = len(self.steps)
        self.learn_reachability(T_world_cam)
        flags = dict(proposals[0].flags)
        disagrees = self._region_disagrees(proposals)
        # A region unlike every hypothesis' prediction (background taken for the object, or
        # joined to it) is set aside: no cue takes the view as evidence, and the planner moves
        # on. Not twice in a row, though: then the hypotheses, made from an earlier region, may
        # be what is wrong, and the costs must decide.
        set_aside = disagrees and not (self.steps and self.steps[-1].flags.get("view_set_aside", False))
        if disagrees:
            flags.update(segmentation_disagrees=True, view_set_aside=set_aside)
        if not set_aside:
            evidence = [p.evidence for p in proposals]
            if any(e is not None for e in evidence):
                self.tracker.add_view(T_world_cam, evidence, [c for p in proposals for c in p.candidates])
                self.seen.append((view, proposals[0]))
        timer.lap("update")
        centre = self.centre_estimate()
        if centre is not None:
            d = T_world_cam[:3, 3] - centre
            self.visited.append(d / np.linalg.norm(d))
        classes = self.tracker.classes(self.sphere.directions) if self.tracker.hypotheses else []
        stop, plan = self._decide(classes, k + 1, T_world_cam)
        timer.lap("planning")
        self._adopt(stop, plan)
        step = Step(
            index=k,
            T_world_cam=np.asarray(T_world_cam, float),
            flags=flags,
            single_view_objects=proposals[0].objects,
            hypotheses=[h.to_json() for h in self.tracker.hypotheses[:8]],
            classes=[{"object": c[0].object, "cost": c[0].cost, "members": len(c)} for c in classes[:8]],
            plan=plan,
            next_view=self._next,
            stop_reason=stop,
            timings_ms=timer.done(),
        )
        self.steps.append(step)
        self._result = None
        return step

    def _region_disagrees(self, proposals: list[Proposal]) -> bool:
        """True when some cue finds the view's object region at odds with every leading hypothesis'
        prediction (needs hypotheses from earlier views, and the meshes)."""
        check = self.params.segmentation_check
        if not check.enabled or self.models is None or not self.tracker.hypotheses:
            return False
        for cue, p in zip(self.cues, proposals, strict=True):
            if p.evidence is not None:
                agreement = cue.agreement(self.tracker.hypotheses, p.evidence, self.models, check)
                if agreement is not None and agreement < check.min_overlap:
                    return True
        return False

    def _adopt(self, stop: StopReason | None, plan: Plan | None) -> None:
        """Make a decision the episode's: the stop reason, or the next view to request."""
        self._next = None
        if stop is None and plan is not None and plan.direction is not None:
            self.requested = plan.direction
            self._next = camera_pose(self.centre_estimate(), plan.direction, self.reachability.distance)
        self.stop_reason = stop

    def refuse_request(self) -> np.ndarray | None:
        """The arm did not take the last requested view (it never started to move, or it came back to
        a view already taken): that direction is out of its reach. Plans again from the last view,
        which counts once; returns the new request, None when the episode ends."""
        if self.done or self.requested is None or not self.steps:
            return None
        self.reachability.mark_unreachable(self.requested)
        step = self.steps[-1]
        step.refused.append(self.requested)
        self.requested = None
        classes = self.tracker.classes(self.sphere.directions) if self.tracker.hypotheses else []
        stop, plan = self._decide(classes, len(self.steps), step.T_world_cam)
        self._adopt(stop, plan)
        step.plan, step.next_view, step.stop_reason = plan, self._next, stop
        self._result = None
        return self._next

    def learn_reachability(self, T_world_cam: np.ndarray) -> None:
        """The arm may stop short of a request: then the requested view is out of reach."""
        centre = self.centre_estimate()
        if self.requested is None or centre is None:
            return
        got = T_world_cam[:3, 3] - centre
        got /= np.linalg.norm(got)
        if got @ self.requested < np.cos(np.radians(self.reachability.blocked_tolerance_deg)):
            self.reachability.mark_unreachable(self.requested)

    def _decide(self, classes: list, views: int, T_world_cam: np.ndarray) -> tuple[StopReason | None, Plan | None]:
        stop, plan = self._stop_or_plan(classes, views, T_world_cam)
        settled = stop in SETTLING
        # Views set aside by the segmentation check confirm nothing: min_views counts evidence.
        if settled and len(self.seen) < self.params.min_views and views < self.params.max_views:
            # The identity is settled, but one silhouette fixes depth only through its scale.
            current = T_world_cam[:3, 3] - classes[0][0].centre_world
            confirm = self.planner.confirm(self.visited, current / np.linalg.norm(current))
            if confirm.direction is not None:
                return None, confirm
        return stop, plan

    def _stop_or_plan(
        self, classes: list, views: int, T_world_cam: np.ndarray
    ) -> tuple[StopReason | None, Plan | None]:
        p = self.params
        if not classes:
            return (StopReason.NO_OBJECT if views >= p.max_views or self.centre_estimate() is None else None), None
        if len(classes) == 1:
            return StopReason.SINGLE_HYPOTHESIS, None
        if classes[1][0].cost - classes[0][0].cost >= p.confidence_margin:
            return StopReason.CONFIDENCE_MARGIN, None
        if views >= p.max_views:
            return StopReason.MAX_VIEWS, None
        current = T_world_cam[:3, 3] - classes[0][0].centre_world
        # Only the classes that keep the margin rule from firing matter for the next view.
        plausible = [c for c in classes if c[0].cost - classes[0][0].cost < p.confidence_margin]
        plan = self.planner.plan(self.tracker, self.visited, current / np.linalg.norm(current), plausible)
        if plan.direction is None:
            return plan.reason, plan
        if plan.separable_pairs == 0:
            return StopReason.INDISTINGUISHABLE, plan
        return None, plan

    def next_view(self) -> np.ndarray | None:
        """T_world_cam of the next camera pose to take, or None when the episode is over."""
        return None if self.done else self._next

    def result(self) -> Result:
        """Best hypothesis so far and why the episode ended (pose refined on the seen views)."""
        if self._result is not None:
            return self._result
        hyps = self.tracker.hypotheses
        if not hyps:
            return Result(None, None, None, self.stop_reason, self.steps, False)
        best = hyps[0]
        centre = self.catalogue.centres[best.object_index]
        T_world_centred = make_transform(best.R_world_obj, best.centre_world)
        refined = None
        m = self.models[best.object_index] if self.models is not None else None
        for i, cue in enumerate(self.cues if m is not None else []):
            # Every cue that refines poses refines the result in turn, on every view it saw.
            seen = [view[i] for view in self.tracker.observations if view[i] is not None]
            fit = cue.refine(m, T_world_centred, seen)
            if fit is not None:
                T_world_centred, before, after = fit
                refined = refined or {}
                if cue.name == "silhouette":  # the keys the silhouette refinement always had
                    refined.update(iou_before=round(before, 4), iou_after=round(after, 4))
                else:
                    refined[cue.name] = {"before": round(before, 6), "after": round(after, 6)}
        classes = self.tracker.classes(self.sphere.directions)
        plausible = [c for c in classes if c[0].cost - classes[0][0].cost < self.params.confidence_margin]
        # Poses of one object that no reachable view can tell apart leave the answer settled: the
        # object is known, and so is its pose up to what the arm could ever check.
        one_object = len({c[0].object for c in plausible}) == 1
        settled = (len(classes) == 1 or self.stop_reason == StopReason.CONFIDENCE_MARGIN
                   or (self.stop_reason == StopReason.INDISTINGUISHABLE and one_object))
        self._result = Result(
            best.object,
            best.cost / max(len(best.costs), 1),
            own_from_centred(T_world_centred, centre),
            self.stop_reason,
            self.steps,
            settled,
            refined,
        )
        return self._result


def propose_all(cues: Sequence[Cue], view: View) -> list[Proposal]:
    """Every cue's proposal for a view; the first object mask a cue finds is handed to the cues
    after it (the depth cue takes the silhouette's segmentation)."""
    out = []
    for cue in cues:
        p = cue.propose(view)
        if view.mask is None and p.mask is not None:
            view = replace(view, mask=p.mask)
        out.append(p)
    return out


def result_document(result: Result, views: list[dict], seconds: float, stop_reason: StopReason | None = None) -> dict:
    """The JSON answer of `~/recognize` and `bag recognize` (schema in the README)."""
    pose = None
    if result.T_world_obj is not None:
        T = result.T_world_obj
        pose = {"matrix": T.tolist(), "position": T[:3, 3].tolist(),
                "orientation": Rotation.from_matrix(T[:3, :3]).as_quat().tolist()}
    return {
        "success": result.success,
        "object": result.object,
        "score": result.score,
        "object_pose": pose,
        "stop_reason": stop_reason or result.stop_reason,
        "views": views,
        "candidates_per_step": [s.classes for s in result.steps],
        "refinement": result.refinement,
        "timings_ms": {"episode": round(seconds * 1e3, 2),
                       "steps": [s.timings_ms for s in result.steps]},
    }
