"""Next best view (A.3): view energy (16)-(18) over the cues, reachability, and the baselines
(random, fixed scan order) in the same code path.

The sphere alignment (12)-(15) is here in the paper's form, but the planner does not call it:
every world hypothesis carries R_world_obj, which is the alignment R1 of (14) for its candidate
in closed form (viewpoint and in-plane rotation at once), and a cue predicts the view from a
world direction d as R_world_obj^T d, which is (15) for every candidate direction in one product.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from scipy.spatial.transform import Rotation

from ..config import params_from_mapping
from ..errors import ConfigError
from ..geometry.frames import look_at_rotation, make_transform, rotation_angle_deg
from ..geometry.viewsphere import ViewSphere
from .cue import Hypothesis
from .hypotheses import HypothesisTracker
from .stop_reasons import StopReason


def alignment_rotation(n_model: np.ndarray, n_scene: np.ndarray, phi: float) -> np.ndarray:
    """R1(phi, theta) = R_v(phi) R_u(theta) (14), aligning a model sphere with the scene sphere.

    u = (ON_R1 x ON'_Rx) / |.|, theta = angle(ON_R1, ON'_Rx) (12); v = ON'_Rx / |ON'_Rx| and
    R_v(phi) the swing about it (13). `n_model` is the candidate's viewpoint on its model
    sphere, `n_scene` the current camera position on the scene sphere.
    """
    a = np.asarray(n_model, float) / np.linalg.norm(n_model)
    b = np.asarray(n_scene, float) / np.linalg.norm(n_scene)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    theta = np.arctan2(s, a @ b)
    if s < 1e-12:
        ortho = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        axis = ortho / np.linalg.norm(ortho)
    else:
        axis = axis / s
    R_u = Rotation.from_rotvec(axis * theta).as_matrix()
    R_v = Rotation.from_rotvec(b * phi).as_matrix()
    return R_v @ R_u


def align_sphere(points: np.ndarray, R1: np.ndarray) -> np.ndarray:
    """T'_R(S) = R1 T_R(S) (15): the model sphere's points in the scene sphere's frame."""
    return np.asarray(points) @ R1.T


def _direction_table(rows) -> tuple[tuple[float, float, float], ...]:
    try:
        table = tuple(tuple(float(x) for x in d) for d in rows)
    except (TypeError, ValueError):
        raise ConfigError("reachability directions must be a list of [x, y, z]") from None
    if any(len(d) != 3 or not np.isfinite(d).all() or not np.linalg.norm(d) > 0 for d in table):
        raise ConfigError("reachability directions must be a list of non-zero [x, y, z]")
    return table


@dataclass(frozen=True)
class Reachability:
    """Which camera directions (from the object centre) the arm can reach.

    Either limits (elevation above the table plane, azimuth interval) or a table of reachable
    directions (e.g. learnt from the arm) within `table_tolerance_deg`. Directions reported
    unreachable at run time are added with `mark_unreachable`.
    """

    elevation_min_deg: float = 10.0
    elevation_max_deg: float = 85.0
    azimuth_min_deg: float = -180.0
    azimuth_max_deg: float = 180.0
    distance: float = 0.45  # metres from the object centre
    table: tuple[tuple[float, float, float], ...] = ()
    table_tolerance_deg: float = 8.0
    blocked: list[np.ndarray] = field(default_factory=list, compare=False)
    blocked_tolerance_deg: float = 8.0

    def __post_init__(self) -> None:
        if self.elevation_min_deg > self.elevation_max_deg or self.azimuth_min_deg > self.azimuth_max_deg:
            raise ConfigError("reachability: min limits must not exceed max limits")
        if not self.distance > 0:
            raise ConfigError(f"reachability: distance must be positive, got {self.distance}")

    @classmethod
    def from_dict(cls, doc: dict | None) -> Reachability:
        """From a mapping (the `reachability` block of config/active.yaml)."""
        return params_from_mapping(cls, doc, "reachability", table=_direction_table,
                                   blocked=lambda rows: [np.asarray(d) for d in _direction_table(rows)])

    def mask(self, directions: np.ndarray) -> np.ndarray:
        """True for each reachable unit direction (n, 3)."""
        d = np.atleast_2d(directions)
        if self.table:
            t = np.asarray(self.table, float)
            t /= np.linalg.norm(t, axis=1, keepdims=True)
            ok = (d @ t.T).max(axis=1) >= np.cos(np.radians(self.table_tolerance_deg))
        else:
            elevation = np.degrees(np.arcsin(np.clip(d[:, 2], -1, 1)))
            azimuth = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
            ok = (
                (elevation >= self.elevation_min_deg)
                & (elevation <= self.elevation_max_deg)
                & (azimuth >= self.azimuth_min_deg)
                & (azimuth <= self.azimuth_max_deg)
            )
        if self.blocked:
            b = np.stack(self.blocked)
            ok &= (d @ b.T).max(axis=1) < np.cos(np.radians(self.blocked_tolerance_deg))
        return ok

    def mark_unreachable(self, direction: np.ndarray) -> None:
        """Remember a direction the arm could not reach."""
        self.blocked.append(np.asarray(direction, float) / np.linalg.norm(direction))


def camera_pose(centre: np.ndarray, direction: np.ndarray, distance: float) -> np.ndarray:
    """T_world_cam of an optical frame at centre + distance * direction looking at the centre."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    return make_transform(look_at_rotation(-d), np.asarray(centre) + distance * d)


@dataclass
class Plan:
    """The planner's answer for one step."""

    direction: np.ndarray | None  # unit direction from the object centre, world frame
    energy: float | None  # E^nu (17) at the chosen view (nbv only)
    energies: np.ndarray | None  # E^vp over the candidate viewpoints (nbv only), -1 if unreachable
    reachable: int
    planning_ms: float
    reason: StopReason | None = None  # why no view was chosen
    separable_pairs: int = 0  # hypothesis pairs some reachable view can tell apart
    confirming: bool = False  # a view that checks a settled answer (see Planner.confirm)

    def to_json(self) -> dict:
        """JSON-ready summary (energies reduced to a few statistics)."""
        e = self.energies[self.energies >= 0] if self.energies is not None else np.zeros(0)
        return {
            "direction": None if self.direction is None else self.direction.tolist(),
            "energy": self.energy,
            "energy_stats": None if e.size == 0 else {
                "max": float(e.max()), "median": float(np.median(e)), "min": float(e.min())
            },
            "reachable_views": self.reachable,
            "separable_pairs": self.separable_pairs,
            "confirming": self.confirming,
            "planning_ms": round(self.planning_ms, 4),
            "reason": self.reason,
        }


@dataclass(frozen=True)
class PlannerParams:
    """Next-best-view choices."""

    tie_tolerance: float = 0.1  # energies within this fraction of the best count as equal
    min_separation_deg: float = 5.0  # never revisit a viewpoint this close to one already used
    max_pairs_hypotheses: int = 12  # only the best hypotheses' classes enter (16)-(17)
    min_energy: float = 1e-4  # pairs never separated by more than this from a reachable view are ignored
    confirm_angle_deg: float = 60.0  # a confirming view (see ActiveParams.min_views) this far from the last
    # What any move costs besides its travel (settling, a new image), as metres of camera travel:
    # among near-equal energies the view of most energy per (travel + overhead) is taken.
    move_overhead_m: float = 0.25

    def __post_init__(self) -> None:
        if not 0 <= self.tie_tolerance < 1:
            raise ConfigError(f"planner.tie_tolerance must be in [0, 1), got {self.tie_tolerance}")
        if not self.move_overhead_m > 0:
            raise ConfigError(f"planner.move_overhead_m must be positive, got {self.move_overhead_m}")


class PlannerKind(StrEnum):
    """How the next view is chosen."""

    NBV = "nbv"  # the view of highest energy (18)
    RANDOM = "random"  # a random reachable view (baseline)
    FIXED = "fixed"  # scan order: the reachable view farthest from every view seen (baseline)
    # The view that best separates the truth from the strongest wrong hypothesis alive; it reads
    # the ground truth, so it serves offline episodes and benchmarks only, as a floor.
    ORACLE = "oracle"


# The planners that work without ground truth: the ROS node, bags and the demo offer these.
ONLINE_PLANNERS = tuple(k for k in PlannerKind if k != PlannerKind.ORACLE)


class Planner:
    """Picks the next camera direction: `nbv` (18), `random`, or `fixed` scan order."""

    def __init__(
        self,
        kind: str,
        sphere: ViewSphere,
        reachability: Reachability,
        params: PlannerParams = PlannerParams(),
        seed: int = 0,
    ) -> None:
        if kind not in set(PlannerKind):
            raise ConfigError(f"planner must be one of {', '.join(PlannerKind)}, got {kind!r}")
        self.kind = PlannerKind(kind)
        self.directions = sphere.directions
        self.reachability = reachability
        self.params = params
        self.rng = np.random.default_rng(seed)
        self.truth: Hypothesis | None = None  # the oracle's ground truth (see set_truth)

    def set_truth(self, truth: Hypothesis) -> None:
        """The true object and pose of the episode, as a hypothesis; read by the oracle only."""
        self.truth = truth

    def candidates(self, visited: list[np.ndarray]) -> np.ndarray:
        """Indices of reachable viewpoints not too close to one already visited."""
        ok = self.reachability.mask(self.directions)
        if visited:
            v = np.stack(visited)
            ok &= (self.directions @ v.T).max(axis=1) < np.cos(np.radians(self.params.min_separation_deg))
        return np.nonzero(ok)[0]

    def plan(
        self,
        tracker: HypothesisTracker,
        visited: list[np.ndarray],
        current: np.ndarray,
        classes: list[list[Hypothesis]] | None = None,
    ) -> Plan:
        """The next direction given the hypothesis classes, the visited directions and the current one."""
        t0 = time.perf_counter()
        cand = self.candidates(visited)
        if len(cand) == 0:
            return Plan(None, None, None, 0, (time.perf_counter() - t0) * 1e3,
                        StopReason.NO_REACHABLE_VIEW)
        # Every planner sees the same energies, so the stop rules do not depend on the planner.
        classes = tracker.classes(self.directions) if classes is None else classes
        leaders = [c[0] for c in classes][: self.params.max_pairs_hypotheses]
        E, separable = self.view_energy(tracker, leaders, self.directions[cand], self.params.min_energy)
        energies = np.full(len(self.directions), -1.0)
        energies[cand] = E
        pick = self._baseline_pick(cand, visited, current)
        if pick is None and self.kind == PlannerKind.ORACLE:
            pick = self._oracle_pick(tracker, leaders, cand, current)
        if pick is None:
            pick = self._nearest_of_best(cand, E, current)
        energy = float(energies[pick])
        ms = (time.perf_counter() - t0) * 1e3
        return Plan(self.directions[pick].copy(), energy, energies, len(cand), ms, separable_pairs=separable)

    def _nearest_of_best(self, cand: np.ndarray, E: np.ndarray, current: np.ndarray) -> int:
        """Among the candidates whose energy is near the best (`tie_tolerance`), the one of most
        energy per unit of move cost: the optical centre's travel on the viewing sphere plus
        `move_overhead_m`. Where every energy is zero, the shortest move."""
        near = np.nonzero(E >= E.max() * (1.0 - self.params.tie_tolerance))[0]
        angle = np.arccos(np.clip(self.directions[cand[near]] @ current, -1.0, 1.0))
        travel = self.reachability.distance * angle
        value = E[near] / (travel + self.params.move_overhead_m) if E.max() > 0 else -travel
        return int(cand[near[np.argmax(value)]])

    def _oracle_pick(self, tracker: HypothesisTracker, hyps: list[Hypothesis], cand: np.ndarray,
                     current: np.ndarray) -> int | None:
        """The candidate that best separates the truth from the strongest wrong hypothesis: the
        best-ranked one of another object, or of the true object at a pose no closer than the
        hypothesis classes' `pose_class_deg` that some candidate view tells from the truth. None
        when no wrong hypothesis is left (the plain rule then chooses)."""
        if self.truth is None:
            raise ConfigError("the oracle planner needs the episode's ground truth (simulate and benchmarks only)")
        if not hyps:
            return None
        E = tracker.pair_energy([self.truth, *hyps], self.directions[cand])[0, 1:]  # (H, V)
        for h, energy in zip(hyps, E, strict=True):
            same_pose = h.object_index == self.truth.object_index and \
                rotation_angle_deg(h.R_world_obj, self.truth.R_world_obj) < tracker.params.pose_class_deg
            if not same_pose and energy.max() > self.params.min_energy:
                return self._nearest_of_best(cand, energy, current)
        return None

    def _baseline_pick(self, cand: np.ndarray, visited: list[np.ndarray], current: np.ndarray) -> int | None:
        """The random or fixed-order choice among candidate views; None for `nbv`."""
        if self.kind == PlannerKind.RANDOM:
            return int(self.rng.choice(cand))
        if self.kind == PlannerKind.FIXED:
            # Scan order: the reachable viewpoint farthest from everything seen so far.
            seen = np.stack(visited) if visited else current[None]
            return int(cand[np.argmin((self.directions[cand] @ seen.T).max(axis=1))])
        return None

    def confirm(self, visited: list[np.ndarray], current: np.ndarray) -> Plan:
        """A view that checks a settled answer from elsewhere (one silhouette leaves depth loose).

        `nbv` takes the reachable view nearest `confirm_angle_deg` from the current one, whose
        baseline turns the first view's depth error into an offset the silhouette shows; the
        baselines choose as they always do.
        """
        t0 = time.perf_counter()
        cand = self.candidates(visited)
        if len(cand) == 0:
            return Plan(None, None, None, 0, (time.perf_counter() - t0) * 1e3,
                        StopReason.NO_REACHABLE_VIEW)
        pick = self._baseline_pick(cand, visited, current)
        if pick is None:
            angle = np.degrees(np.arccos(np.clip(self.directions[cand] @ current, -1.0, 1.0)))
            pick = int(cand[np.argmin(np.abs(angle - self.params.confirm_angle_deg))])
        return Plan(self.directions[pick].copy(), None, None, len(cand), (time.perf_counter() - t0) * 1e3,
                    confirming=True)

    def view_energy(
        self, tracker: HypothesisTracker, hyps: list[Hypothesis], directions: np.ndarray, min_energy: float = 0.0
    ) -> tuple[np.ndarray, int]:
        """E^vp = min over candidate pairs of (16) at each direction (17), and the separable pairs.

        Pairs that no candidate direction separates by more than `min_energy` cannot be told
        apart from here; they are left out of the minimum so that they do not hide the views
        that settle every other pair. All zeros when no pair is separable.
        """
        if len(hyps) < 2:
            return np.zeros(len(directions)), 0
        E = tracker.pair_energy(hyps, directions)  # (H, H, V), the cues' energies summed
        iu = np.triu_indices(len(hyps), 1)
        pairs = E[iu]  # (P, V)
        separable = pairs.max(axis=1) > min_energy
        if not separable.any():
            return np.zeros(len(directions)), 0
        return pairs[separable].min(axis=0), int(separable.sum())

