"""Hypotheses across views (A.3): object + pose in the world, scored on every view seen so far.

A hypothesis is an object with the orientation and centre of its model frame in the world.
It predicts, for any camera pose, which database view the camera should see and at what
in-plane rotation, scale and image position; a new silhouette is matched against that
prediction with (9)-(11) and the misfit is added to the hypothesis' cost (a negative log
likelihood up to a constant). Hypotheses are never dropped for one bad view: they fall out
when their cost exceeds the best by a margin, and new ones can enter from a fresh
full-database match at any view, scored on all earlier views too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..geometry.frames import (
    centred_from_own,
    chordal_mean,
    invert_transform,
    make_transform,
    own_from_centred,
    rot_z,
    rotation_between,
    rotations_from_z,
    twist,
)
from ..silhouette.database import Database
from ..silhouette.match import constrained_fit, pose_search
from ..silhouette.recognizer import Candidate, SceneContour


@dataclass(frozen=True)
class HypothesisParams:
    """Weights of the per-view cost and the bookkeeping thresholds."""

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


@dataclass
class Observation:
    """One view: its scene contour (in a camera aimed at it) and where the camera was."""

    scene: SceneContour
    Zh: np.ndarray
    T_world_cam: np.ndarray


@dataclass
class Hypothesis:
    """An object and the pose of its centred model frame in the world, with its evidence."""

    object_index: int
    object: str
    R_world_obj: np.ndarray
    centre_world: np.ndarray
    costs: list[float] = field(default_factory=list)  # one per view seen so far
    born: int = 0
    members: int = 1  # equivalent hypotheses merged into this one
    estimates: list[np.ndarray] = field(default_factory=list)  # per-view rotation estimates
    # Per-view (centre, unit viewing ray): a view fixes the centre across its ray far better than
    # along it, where only the silhouette's scale speaks.
    centre_estimates: list[tuple[np.ndarray, np.ndarray | None]] = field(default_factory=list)

    def fuse(self, R: np.ndarray) -> None:
        """Add one view's rotation estimate; the rotation becomes the mean over all estimates."""
        if not self.estimates:
            self.estimates.append(self.R_world_obj)
        self.estimates.append(R)
        n = len(self.estimates)
        self.R_world_obj = chordal_mean(np.stack(self.estimates), np.full(n, 1.0 / n))

    def fuse_centre(self, centre: np.ndarray, ray: np.ndarray, depth_sigma_ratio: float) -> None:
        """Add one view's centre estimate and triangulate: each view weighs its depth direction
        `depth_sigma_ratio`^2 times less than the directions across its ray."""
        if not self.centre_estimates:
            self.centre_estimates.append((self.centre_world, None))
        self.centre_estimates.append((np.asarray(centre, float), np.asarray(ray, float)))
        info, rhs = np.zeros((3, 3)), np.zeros(3)
        for c, u in self.centre_estimates:
            W = np.eye(3) if u is None else np.eye(3) - (1.0 - depth_sigma_ratio**-2) * np.outer(u, u)
            info += W
            rhs += W @ c
        self.centre_world = np.linalg.solve(info, rhs)

    @property
    def cost(self) -> float:
        """Accumulated cost over all views."""
        return float(sum(self.costs))

    def T_world_obj(self, centre_offset: np.ndarray) -> np.ndarray:
        """Pose of the object's own frame in the world (`centre_offset` = model centre in that frame)."""
        return own_from_centred(make_transform(self.R_world_obj, self.centre_world), centre_offset)

    def to_json(self) -> dict:
        """JSON-ready summary."""
        return {
            "object": self.object,
            "cost": self.cost,
            "costs": [round(c, 4) for c in self.costs],
            "born": self.born,
            "members": self.members,
            "centre_world": self.centre_world.tolist(),
        }


class HypothesisTracker:
    """Keeps the hypotheses of one episode and the observations they are scored on."""

    def __init__(self, db: Database, R_dbcam_obj: np.ndarray, params: HypothesisParams = HypothesisParams()):
        self.db = db
        self.params = params
        self.R_dbcam_obj = R_dbcam_obj  # (V, 3, 3)
        self.distance = db.distances
        self.centres = db.centres
        self.unit_moduli = db.unit_moduli
        self.observations: list[Observation] = []
        self.hypotheses: list[Hypothesis] = []

    # -- prediction -------------------------------------------------------------------------
    def predicted_rows(self, hyps: list[Hypothesis], directions_world: np.ndarray) -> np.ndarray:
        """Database row each hypothesis predicts from each world viewing direction: (H, V)."""
        R = np.stack([h.R_world_obj for h in hyps])  # (H, 3, 3)
        d_obj = np.einsum("hji,vj->hvi", R, directions_world)  # R^T d
        view = np.argmax(d_obj @ self.db.directions.T, axis=2)  # nearest database viewpoint
        obj = np.array([h.object_index for h in hyps])
        return self.db.lookup[obj[:, None], view]

    def score(self, hyps: list[Hypothesis], obs: Observation) -> np.ndarray:
        """Cost of one view for each hypothesis: silhouette misfit at the predicted rotation,
        scale misfit and image-position misfit, in units of their sigmas."""
        if not hyps:
            return np.zeros(0)
        p, db = self.params, self.db
        T_cam_world = invert_transform(obs.T_world_cam)
        cam_pos = obs.T_world_cam[:3, 3]
        R = np.stack([h.R_world_obj for h in hyps])
        c = np.stack([h.centre_world for h in hyps])
        obj = np.array([h.object_index for h in hyps])
        to_cam = cam_pos - c
        dist = np.linalg.norm(to_cam, axis=1)
        d_obj = np.einsum("hji,hj->hi", R, to_cam / dist[:, None])
        nearest = np.argmax(d_obj @ db.directions.T, axis=1)
        views = np.concatenate([nearest[:, None], db.neighbours[nearest]], axis=1)  # (H, M)
        rows = np.where(views >= 0, db.lookup[obj[:, None], np.maximum(views, 0)], -1)
        # Predicted rotation of the model in a camera aimed at the predicted centre.
        p_cam = c @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
        rays = p_cam / np.linalg.norm(p_cam, axis=1)[:, None]
        # A centre behind the camera (a hypothesis gone wild) needs the general formula.
        R_cam_lcam = rotations_from_z(rays) if (rays[:, 2] > -0.9).all() else rotation_between(
            np.array([[0.0, 0.0, 1.0]]), rays)
        R_lcam_obj = np.einsum("hji,jk,hkl->hil", R_cam_lcam, T_cam_world[:3, :3], R)
        phi = twist(R_lcam_obj[:, None] @ np.transpose(self.R_dbcam_obj[np.maximum(views, 0)], (0, 1, 3, 2)))
        valid = rows >= 0
        flat_rows = rows[valid]
        _, lam, f = constrained_fit(obs.Zh, db.S[flat_rows], phi[valid], db.k_index, db.n_samples)
        F = np.full(rows.shape, np.inf)
        L = np.ones(rows.shape)
        F[valid], L[valid] = f, lam
        best = np.argmin(F, axis=1)
        idx = np.arange(len(hyps))
        f_best, lam_best, row_best = F[idx, best], L[idx, best], rows[idx, best]
        lam_pred = self.distance[obj] / np.linalg.norm(p_cam, axis=1)
        scale_cost = (np.log(np.maximum(lam_best, 1e-9) / lam_pred) / p.sigma_scale) ** 2
        # Where the prediction puts the object centre against where this view's fit puts it.
        q = lam_best * np.exp(1j * phi[idx, best])
        centre_v = obs.scene.Z[0] / db.n_samples - q * db.centroid[np.maximum(row_best, 0)]
        ray_v = np.column_stack([centre_v.real, centre_v.imag, np.ones(len(hyps))])
        ray_cam = ray_v @ obs.scene.R_cam_vcam.T
        cos = np.einsum("hi,hi->h", ray_cam / np.linalg.norm(ray_cam, axis=1)[:, None],
                        p_cam / np.linalg.norm(p_cam, axis=1)[:, None])
        angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        cost = f_best / p.sigma_f + scale_cost + (angle / p.sigma_position_deg) ** 2
        return np.minimum(np.where(np.isfinite(cost), cost, p.max_view_cost), p.max_view_cost)

    def estimate(self, hyps: list[Hypothesis], obs: Observation) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each hypothesis' own pose from this view: a free pose fit (9)-(11) on the database
        views it predicts (nearest and neighbours), blended by fit, in world coordinates."""
        if not hyps:
            return []
        db = self.db
        T_world_cam = obs.T_world_cam
        cam_pos = T_world_cam[:3, 3]
        R = np.stack([h.R_world_obj for h in hyps])
        c = np.stack([h.centre_world for h in hyps])
        obj = np.array([h.object_index for h in hyps])
        to_cam = cam_pos - c
        d_obj = np.einsum("hji,hj->hi", R, to_cam / np.linalg.norm(to_cam, axis=1)[:, None])
        nearest = np.argmax(d_obj @ db.directions.T, axis=1)
        views = np.concatenate([nearest[:, None], db.neighbours[nearest]], axis=1)  # (H, M)
        rows = np.where(views >= 0, db.lookup[obj[:, None], np.maximum(views, 0)], -1)
        valid = rows >= 0
        _, q_flat, f_flat = pose_search(obs.Zh, db.S[rows[valid]], db.k_index, db.n_samples)
        F = np.full(rows.shape, np.inf)
        Q = np.ones(rows.shape, complex)
        F[valid], Q[valid] = f_flat, q_flat
        out = []
        for h, f, q, v, r in zip(hyps, F, Q, views, rows, strict=True):
            b = int(np.argmin(f))
            centre_v = obs.scene.Z[0] / db.n_samples - q[b] * db.centroid[r[b]]
            ray = np.array([centre_v.real, centre_v.imag, 1.0])
            ray /= np.linalg.norm(ray)
            R_cam_lcam = obs.scene.R_cam_vcam @ rotation_between(np.array([0.0, 0.0, 1.0]), ray)
            ok = np.isfinite(f)
            R_world = T_world_cam[:3, :3] @ R_cam_lcam @ rot_z(np.angle(q[ok])) @ self.R_dbcam_obj[v[ok]]
            w = np.where(f[ok] <= 2.0 * f[b] + 1e-6, 1.0 / np.maximum(f[ok], 1e-9), 0.0)
            depth = self.distance[h.object_index] / abs(q[b])
            centre = cam_pos + T_world_cam[:3, :3] @ (obs.scene.R_cam_vcam @ (depth * ray))
            out.append((chordal_mean(R_world, w / w.sum()), centre))
        return out

    # -- bookkeeping ------------------------------------------------------------------------
    def from_candidates(self, candidates: list[Candidate], T_world_cam: np.ndarray, born: int) -> list[Hypothesis]:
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
                                  centre_estimates=[(centre, ray / np.linalg.norm(ray))]))
        return out

    def add_view(self, obs: Observation, candidates: list[Candidate]) -> None:
        """Score every hypothesis on the new view, admit new ones (scored on all views), prune."""
        self.observations.append(obs)
        k = len(self.observations) - 1
        for h, cost in zip(self.hypotheses, self.score(self.hypotheses, obs), strict=True):
            h.costs.append(float(cost))
        # Fuse each hypothesis' pose with this view's estimate when they agree (a symmetric
        # object may be fitted at a symmetric copy, whose centre the database view's centroid
        # places differently: that estimate is not fused).
        cos_limit = np.cos(np.radians(self.params.fuse_max_angle_deg))
        cam = obs.T_world_cam[:3, 3]
        for h, (R, c) in zip(self.hypotheses, self.estimate(self.hypotheses, obs), strict=True):
            if (np.trace(h.R_world_obj.T @ R) - 1) / 2 > cos_limit and np.linalg.norm(c - h.centre_world) < 0.03:
                h.fuse(R)
                h.fuse_centre(c, (c - cam) / np.linalg.norm(c - cam), self.params.depth_sigma_ratio)
        fresh = [h for h in self.from_candidates(candidates, obs.T_world_cam, k) if not self._duplicate(h)]
        if fresh:
            per_view = np.stack([self.score(fresh, o) for o in self.observations])  # (views, new)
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
        # Energy (16) only where it can matter: same object, poses apart; per object, all pairs
        # at once as one batched matrix product over the viewpoints. The median is robust, so a
        # quarter of the viewpoints (one child face per parent of the tessellation) suffices.
        directions = directions_world[::4] if len(directions_world) >= 80 else directions_world
        for o in np.unique(obj):
            members = np.nonzero(obj == o)[0]
            if len(members) < 2 or near[np.ix_(members, members)].all():
                continue
            rows = self.predicted_rows([hyps[k] for k in members], directions)  # (m, V)
            M = np.transpose(self.unit_moduli[rows], (1, 0, 2))  # (V, m, 2K)
            gram = M @ np.transpose(M, (0, 2, 1))  # (V, m, m)
            sq = np.einsum("vii->vi", gram)
            energy = np.maximum(sq[:, :, None] + sq[:, None, :] - 2 * gram, 0) / self.db.n_samples
            eq = np.median(energy, axis=0) < self.params.equivalence_energy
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


def pair_energy(moduli: np.ndarray, n: int) -> np.ndarray:
    """Fourier energy (16) between every pair of predictions: moduli (H, V, 2K) -> (H, H, V)."""
    moduli = moduli.astype(np.float32, copy=False)
    sq = np.einsum("hvk,hvk->hv", moduli, moduli)
    cross = np.einsum("hvk,gvk->hgv", moduli, moduli)
    return np.maximum(sq[:, None, :] + sq[None, :, :] - 2.0 * cross, 0.0) / n
