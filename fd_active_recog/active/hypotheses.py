"""Hypotheses across views (A.3): object + pose in the world, scored on every view seen so far.

A hypothesis is an object with the orientation and centre of its model frame in the world.
Each cue scores it on each view (the silhouette cue: the misfit of the silhouette that it
predicts, with (9)-(11)), and the costs of all cues add up to the hypothesis' cost, a negative
log likelihood up to a constant. Hypotheses are never dropped for one bad view: they fall out
when their cost exceeds the best by a margin, and new ones can enter from any view's proposals,
scored on all earlier views too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..geometry.frames import centred_from_own
from .cue import Catalogue, Cue, Hypothesis, PoseCandidate


@dataclass(frozen=True)
class HypothesisParams:
    """Weights of the per-view cost and the bookkeeping thresholds.

    The three sigmas are the silhouette cue's units of cost (the `hypotheses` block of an active
    parameter file holds them for compatibility); the rest is the tracker's own.
    """

    sigma_f: float = 0.01  # normalised fine residual that counts as one unit of cost
    sigma_scale: float = 0.08  # relative scale misfit of one unit
    sigma_position_deg: float = 1.5  # angle between predicted and seen object centre, one unit
    max_view_cost: float = 50.0  # one view can add at most this much (robust to outliers)
    prune_margin: float = 25.0  # drop hypotheses whose cost exceeds the best by this
    max_hypotheses: int = 24
    duplicate_angle_deg: float = 12.0  # same object, rotations closer than this, centres near: duplicates
    duplicate_distance: float = 0.02  # metres
    # Median over all viewpoints of (16) below which two poses of one object are equivalent: measured
    # ~3e-7 for symmetric copies (cylinder about its axis, cube by 90 deg) against >= 4.5e-6 for
    # poses 20 deg apart; the maximum is dominated by the database's viewpoint spacing.
    equivalence_energy: float = 1.2e-6
    new_per_view: int = 8  # fresh single-view candidates considered at each view
    fuse_max_angle_deg: float = 15.0  # a view's pose estimate is fused when this close to the hypothesis
    depth_sigma_ratio: float = 10.0  # one view's centre error along its ray over that across it
    pose_class_deg: float = 25.0  # poses of one object closer than this (centres within 3 cm) are one class

    def __post_init__(self) -> None:
        if min(self.sigma_f, self.sigma_scale, self.sigma_position_deg) <= 0:
            raise ConfigError("hypothesis sigmas must be positive")
        if self.depth_sigma_ratio < 1:
            raise ConfigError(f"depth_sigma_ratio must be >= 1, got {self.depth_sigma_ratio}")
        if self.prune_margin <= 0 or self.max_hypotheses < 1:
            raise ConfigError("prune_margin must be positive and max_hypotheses >= 1")


class HypothesisTracker:
    """Keeps the hypotheses of one episode and the views they are scored on, through the cues."""

    def __init__(self, catalogue: Catalogue, cues: Sequence[Cue], params: HypothesisParams = HypothesisParams()):
        if not cues:
            raise ConfigError("an episode needs at least one cue")
        self.params = params
        self.cues = list(cues)
        self.centres = catalogue.centres
        self.observations: list[list[Any]] = []  # per view, each cue's evidence (None: it saw nothing)
        self.hypotheses: list[Hypothesis] = []

    def view_cost(self, hyps: list[Hypothesis], evidence: list[Any]) -> np.ndarray:
        """Cost of one view for each hypothesis: the sum over the cues that saw something there,
        each cue's cost at most `max_view_cost` (one bad view must not decide alone)."""
        cap = self.params.max_view_cost
        total = np.zeros(len(hyps))
        for cue, seen in zip(self.cues, evidence, strict=True):
            if seen is not None and hyps:
                cost = cue.score(hyps, seen)
                total += np.minimum(np.where(np.isfinite(cost), cost, cap), cap)
        return total

    def pair_energy(self, hyps: list[Hypothesis], directions_world: np.ndarray) -> np.ndarray:
        """How well each direction tells each pair apart, summed over the cues: (H, H, V)."""
        return sum(cue.pair_energy(hyps, directions_world) for cue in self.cues)

    # -- bookkeeping ------------------------------------------------------------------------
    def from_candidates(self, candidates: Sequence[PoseCandidate], T_world_cam: np.ndarray,
                        born: int) -> list[Hypothesis]:
        """World hypotheses from single-view candidates (their own-frame poses in the camera)."""
        # Each object's best candidate first: many equally good views of one object (any view
        # of a sphere) must not crowd out a rival object that the next view could confirm.
        seen: set[int] = set()
        leaders, rest = [], []
        for c in candidates:
            (rest if c.object_index in seen else leaders).append(c)
            seen.add(c.object_index)
        out = []
        for c in (leaders + rest)[: self.params.new_per_view]:
            T_world_centred = centred_from_own(T_world_cam @ c.T_cam_obj, self.centres[c.object_index])
            R, centre = T_world_centred[:3, :3], T_world_centred[:3, 3]
            ray = centre - T_world_cam[:3, 3]
            out.append(Hypothesis(c.object_index, c.object, R, centre, born=born,
                                  centre_estimates=[(centre, ray / np.linalg.norm(ray))],
                                  latent=getattr(c, "latent", None)))
        return out

    def add_view(self, T_world_cam: np.ndarray, evidence: list[Any], candidates: Sequence[PoseCandidate]) -> None:
        """Score every hypothesis on the new view (`evidence`: each cue's, in cue order), admit the
        new candidates as hypotheses (scored on all views), prune."""
        self.observations.append(evidence)
        k = len(self.observations) - 1
        for h, cost in zip(self.hypotheses, self.view_cost(self.hypotheses, evidence), strict=True):
            h.costs.append(float(cost))
        # Fuse each hypothesis' pose with this view's estimates when they agree (a symmetric
        # object may be fitted at a symmetric copy, whose centre the database view's centroid
        # places differently: that estimate is not fused).
        cos_limit = np.cos(np.radians(self.params.fuse_max_angle_deg))
        cam = T_world_cam[:3, 3]
        for cue, seen in zip(self.cues, evidence, strict=True):
            estimates = cue.estimate(self.hypotheses, seen) if seen is not None and self.hypotheses else None
            if estimates is None:  # the cue gives no pose of its own
                continue
            for h, (R, c) in zip(self.hypotheses, estimates, strict=True):
                if (np.trace(h.R_world_obj.T @ R) - 1) / 2 > cos_limit and np.linalg.norm(c - h.centre_world) < 0.03:
                    h.fuse(R)
                    h.fuse_centre(c, (c - cam) / np.linalg.norm(c - cam), self.params.depth_sigma_ratio)
        fresh = [h for h in self.from_candidates(candidates, T_world_cam, k) if not self._duplicate(h)]
        if fresh:
            per_view = np.stack([self.view_cost(fresh, seen) for seen in self.observations])  # (views, new)
            for h, col in zip(fresh, per_view.T, strict=True):
                h.costs = [float(x) for x in col]
            self.hypotheses.extend(fresh)
        self._prune()

    def _duplicate(self, new: Hypothesis) -> bool:
        """True when a hypothesis of the same object already sits at (nearly) this pose."""
        p = self.params
        same = [h for h in self.hypotheses if h.object_index == new.object_index]
        if not same:
            return False
        R = np.stack([h.R_world_obj for h in same])
        cos = (np.einsum("hij,ij->h", R, new.R_world_obj) - 1.0) / 2.0
        dist = np.linalg.norm(np.stack([h.centre_world for h in same]) - new.centre_world, axis=1)
        return bool(np.any((cos > np.cos(np.radians(p.duplicate_angle_deg))) & (dist < p.duplicate_distance)))

    def _prune(self) -> None:
        p = self.params
        if not self.hypotheses:
            return
        self.hypotheses.sort(key=lambda h: h.cost)
        best = self.hypotheses[0].cost
        self.hypotheses = [h for h in self.hypotheses if h.cost <= best + p.prune_margin][: p.max_hypotheses]

    def classes(self, directions_world: np.ndarray) -> list[list[Hypothesis]]:
        """Hypotheses grouped into classes that no viewpoint can tell apart (same object, poses
        whose predicted silhouettes agree from every direction, e.g. by symmetry); best first."""
        hyps = self.hypotheses
        if not hyps:
            return []
        R = np.stack([h.R_world_obj for h in hyps])
        cos = (np.einsum("aji,bji->ab", R, R) - 1.0) / 2.0
        c = np.stack([h.centre_world for h in hyps])
        near = (cos > np.cos(np.radians(self.params.pose_class_deg))) & (
            np.linalg.norm(c[:, None] - c[None], axis=2) < 0.03
        )
        obj = np.array([h.object_index for h in hyps])
        same_object = obj[:, None] == obj[None, :]
        indistinct = near & same_object
        # The cues' energy only where it can matter: same object, poses apart; per object, all
        # pairs at once over the viewpoints. The median is robust, so a
        # quarter of the viewpoints (one child face per parent of the tessellation) suffices.
        directions = directions_world[::4] if len(directions_world) >= 80 else directions_world
        for o in np.unique(obj):
            members = np.nonzero(obj == o)[0]
            if len(members) < 2 or near[np.ix_(members, members)].all():
                continue
            energy = self.pair_energy([hyps[k] for k in members], directions)  # (m, m, V)
            eq = np.median(energy, axis=2) < self.params.equivalence_energy
            indistinct[np.ix_(members, members)] |= eq
        groups: list[list[Hypothesis]] = []
        assigned = np.full(len(hyps), -1)
        for i in range(len(hyps)):  # hyps are sorted by cost: each class is led by its best
            if assigned[i] >= 0:
                continue
            assigned[i] = len(groups)
            members = [hyps[i]]
            for j in range(i + 1, len(hyps)):
                if assigned[j] < 0 and same_object[i, j] and indistinct[i, j]:
                    assigned[j] = assigned[i]
                    members.append(hyps[j])
            groups.append(members)
        return groups
