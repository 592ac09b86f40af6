"""The depth cue (B) behind the engine's cue interface: class distance (5) over the database's
depth signatures, per-view hypothesis costs at the view each hypothesis predicts, the energy
between predicted depth signatures, and point-to-plane ICP for the final pose.

A view's cost for a database row has two parts, each in units of how much it changes over one
step of the database's view sphere (the median, over rows, of the change to the nearest
same-object neighbour): the distance (6) between the signatures, and the log ratio of the
clouds' metric sizes, which the scale-invariant descriptors cannot see (a mug and a smaller
mug). A cost of 1 is a misfit of one such step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..active.cue import Cue, Hypothesis, Proposal, View
from ..errors import ConfigError, FdError
from ..geometry.frames import make_transform, rot_z, rotation_between
from ..objects.models import ObjectModel
from .cloud import OrientedCloud, cloud_from_depth
from .descriptors import view_signatures
from .distances import grouped_min, pairwise
from .icp import IcpParams, SurfaceSamples, icp_point_to_plane
from .views import DepthViews, cloud_size

MIN_SIZE_SIGMA = 0.02  # a 2 % size difference is at the level of voxel and sensor noise
# A camera nearer or farther than the database's sees a little less or more of a convex object's
# surface, and its cloud's size changes by a few per cent: that much size misfit is free.
SIZE_TOLERANCE = 0.05  # log ratio
ENERGY_COMPONENTS = 16
ENERGY_DEAD_ZONE = 6.0  # sigmas (2, 4, 6 measured: docs/benchmarks.md)
ROLLS = 24  # in-plane rotations tried for a depth-only candidate (CVFH does not see the roll)
ROLL_POINTS = 64  # cloud points the roll search uses
# The roll search fits on every 4th ICP sample: a point-to-plane residual hardly depends on the
# samples' spacing within the surface, and wrong rolls, whose points lie up to four leaves off
# it, search a ring of cells a quarter as full.
ROLL_SAMPLE_STRIDE = 4


@dataclass(frozen=True)
class DepthCandidate:
    """An object and the pose its best-matching database view implies."""

    object_index: int
    object: str
    T_cam_obj: np.ndarray
    row: int
    distance: float  # (6) to that view, in sigmas


@dataclass
class DepthEvidence:
    """One view as the depth cue keeps it: the object's cloud, its signatures, the camera pose."""

    cloud: OrientedCloud
    signatures: np.ndarray  # (S, bins)
    T_world_cam: np.ndarray
    log_size: float  # log of the cloud's metric size (cloud_size)
    # Cost of every database row, made the first time a caller needs them all (DepthCue.row_costs).
    all_row_costs: np.ndarray | None = None

    @property
    def points_world(self) -> np.ndarray:
        """The cloud in the world frame."""
        T = self.T_world_cam
        return self.cloud.points @ T[:3, :3].T + T[:3, 3]


class DepthCue(Cue):
    """Method B as a cue; needs a database built with depth (`build-db --depth`)."""

    name = "depth"

    def __init__(self, db, models: Sequence[ObjectModel | None] | None = None, icp: IcpParams | None = IcpParams(),
                 max_candidates: int = 8, energy_unit: float = 0.01) -> None:
        # max_candidates 0: the cue scores the hypotheses other cues propose and proposes none.
        """`db` a Database with depth views; `models` (database order) for poses and ICP;
        `energy_unit` the energy one sigma of depth misfit is worth beside the other cues'
        (the silhouette cue's energy is in units of its fine residual, sigma_f per unit cost)."""
        if db.depth is None:
            raise ConfigError("the depth cue needs a database built with 'build-db --depth'")
        self.db = db
        self.depth: DepthViews = db.depth
        self.settings = self.depth.settings
        self.descriptor = self.settings.match_descriptor
        self.kind = self.settings.distance
        self.icp = icp
        self.max_candidates = max_candidates
        self.energy_unit = energy_unit
        n_rows = len(db.view_object)
        sig = self.depth.signatures[self.descriptor].astype(np.float64)
        self.sig_row = self.depth.rows[self.descriptor]
        # Each row's signatures as one slice of a row-sorted copy: costs of a few rows touch only theirs.
        by_row = np.argsort(self.sig_row, kind="stable")
        self._sig_by_row = sig[by_row]
        self._sig_start = np.searchsorted(self.sig_row[by_row], np.arange(n_rows + 1))
        self.has_depth = np.zeros(n_rows, bool)
        self.has_depth[self.sig_row] = True
        # One vector per row for the energy between predictions: the mean of its signatures.
        counts = np.bincount(self.sig_row, minlength=n_rows)
        pooled = np.zeros((n_rows, sig.shape[1]))
        np.add.at(pooled, self.sig_row, sig)
        self.pooled = pooled / np.maximum(counts, 1)[:, None]
        self.sigma = self._sigma(lambda a, b: np.abs(a - b).sum(axis=-1) * np.sqrt(2.0), self.pooled)
        self.log_size = np.log(np.where(self.has_depth, self.depth.size, 1.0)).astype(np.float64)
        self.size_sigma = max(self._sigma(lambda a, b: np.abs(a - b)[..., 0], self.log_size[:, None]),
                              MIN_SIZE_SIGMA)
        # The planner compares predicted signatures for every pair and candidate view: in the
        # leading principal components of the pooled signatures (L2 there), a few numbers each.
        centred = self.pooled - self.pooled[self.has_depth].mean(axis=0)
        _, _, Vt = np.linalg.svd(centred[self.has_depth], full_matrices=False)
        self.energy_coords = (centred @ Vt[:ENERGY_COMPONENTS].T).astype(np.float32)
        self.energy_sigma = self._sigma(lambda a, b: np.linalg.norm(a - b, axis=-1), self.energy_coords)
        self.models = list(models) if models is not None else [None] * len(db.object_names)
        self._samples: dict[int, SurfaceSamples] = {}
        self._roll_samples: dict[int, SurfaceSamples] = {}
        self.R_dbcam_obj = np.transpose(db.view_rotations(), (0, 2, 1))

    def _sigma(self, dist, X: np.ndarray) -> float:
        """Median over rows of `dist` to the nearest same-object view-sphere neighbour in X."""
        db = self.db
        rows = db.rows_around(db.view_object, db.view_index)[1][:, 1:]  # (T, M) each row's neighbours
        ok = (rows >= 0) & self.has_depth[np.maximum(rows, 0)] & self.has_depth[:, None]
        d = dist(X[:, None, :], X[np.maximum(rows, 0)])
        nearest = np.where(ok, d, np.inf).min(axis=1)
        finite = nearest[np.isfinite(nearest) & (nearest > 0)]
        return float(np.median(finite)) if len(finite) else 1.0

    # -- the cue interface ------------------------------------------------------------------
    def observe(self, view: View) -> DepthEvidence:
        """The view's cloud and its signatures (row costs follow on demand, `row_costs`); an FdError
        when the depth is unusable."""
        if view.depth is None:
            raise FdError("no depth image")
        cloud = cloud_from_depth(np.asarray(view.depth), view.camera, view.mask, self.settings.cloud)
        sig = view_signatures(cloud, self.descriptor, self.settings.describe_params(cloud))
        return DepthEvidence(cloud, sig, np.asarray(view.T_world_cam, float), float(np.log(cloud_size(cloud))))

    def row_costs(self, evidence: DepthEvidence, rows: np.ndarray | None = None) -> np.ndarray:
        """The view's cost at database rows (all of them, or `rows`), in sigmas: the class distance
        (5) over each row's signatures (inf for a row without depth), plus the size misfit."""
        if rows is None:
            if evidence.all_row_costs is None:
                evidence.all_row_costs = self._row_costs(evidence, np.arange(len(self.db.view_object)))
            return evidence.all_row_costs
        if evidence.all_row_costs is not None:
            return evidence.all_row_costs[rows]
        return self._row_costs(evidence, np.asarray(rows, np.int64))

    def _row_costs(self, evidence: DepthEvidence, rows: np.ndarray) -> np.ndarray:
        lo, hi = self._sig_start[rows], self._sig_start[rows + 1]
        counts = hi - lo
        if not counts.any():
            return np.full(len(rows), np.inf)
        size_cost = np.maximum(np.abs(evidence.log_size - self.log_size[rows]) - SIZE_TOLERANCE, 0.0) / self.size_sigma
        # The signatures of the asked rows, in order, and which of the asked rows each belongs to.
        owner = np.repeat(np.arange(len(rows)), counts)
        index = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts) + np.repeat(lo, counts)
        D = pairwise(self.kind, evidence.signatures, self._sig_by_row[index]).min(axis=0, keepdims=True)
        return grouped_min(D, owner, len(rows))[0] / self.sigma + size_cost

    def propose(self, view: View, with_candidates: bool | None = None) -> Proposal:
        """Candidates ranked by the class distance (5) (none when `with_candidates` is False, or
        by default when the cue was made with max_candidates 0); the cloud and row distances as
        evidence."""
        if view.depth is None:
            return Proposal([], None, {"no_depth": True})
        try:
            evidence = self.observe(view)
        except FdError as exc:
            return Proposal([], None, {"depth_unusable": True, "depth_error": str(exc)})  # type: ignore[dict-item]
        wanted = self.max_candidates > 0 if with_candidates is None else with_candidates
        return Proposal(self.candidates(evidence) if wanted else [], evidence, {})

    def candidates(self, evidence: DepthEvidence) -> list[DepthCandidate]:
        """Each object's best row, best objects first, with the pose that row implies."""
        db = self.db
        row_cost = self.row_costs(evidence)
        best_per_object = grouped_min(row_cost[None], db.view_object, len(db.object_names))[0]
        order = [int(o) for o in np.argsort(best_per_object) if np.isfinite(best_per_object[o])]
        out = []
        for o in order[: self.max_candidates]:
            rows = np.nonzero(db.view_object == o)[0]
            row = int(rows[np.argmin(row_cost[rows])])
            out.append(DepthCandidate(o, db.object_names[o], self.pose_from_row(evidence, row), row,
                                      float(row_cost[row])))
        return out

    def pose_from_row(self, evidence: DepthEvidence, row: int) -> np.ndarray:
        """T_cam_obj (own frame) a database row implies for the observed cloud: the row's view
        turned onto the cloud's ray, the roll and centre that fit the mesh best."""
        db = self.db
        o, v = int(db.view_object[row]), int(db.view_index[row])
        c_obs = evidence.cloud.points.mean(axis=0)
        R_cam_lcam = rotation_between(np.array([0.0, 0.0, 1.0]), c_obs / np.linalg.norm(c_obs))
        R_cands = R_cam_lcam @ rot_z(np.linspace(0, 2 * np.pi, ROLLS, endpoint=False)) @ self.R_dbcam_obj[v]
        samples = self.samples(o)
        if samples is None:  # no mesh: roll 0 and the centre one radius behind the cloud's centroid
            centre = c_obs + c_obs / np.linalg.norm(c_obs) * float(db.manifest["objects"][o]["radius"]) * 0.5
            return self._own(o, make_transform(R_cands[0], centre))
        direction = db.directions[v]
        visible = samples.points[samples.normals @ direction > 0]
        m_vis = visible.mean(axis=0) if len(visible) else np.zeros(3)
        # Every roll at once, on an even subset of the cloud: the roll only needs the outline of
        # the fit, and the candidates of every object are searched on every view.
        pts = evidence.cloud.points[:: max(1, len(evidence.cloud) // ROLL_POINTS)]
        t = c_obs[None, :] - np.einsum("rij,j->ri", R_cands, m_vis)  # (rolls, 3) centres
        q = np.einsum("rji,rnj->rni", R_cands, pts[None, :, :] - t[:, None, :])  # into the model frame
        limit = 4 * evidence.cloud.leaf
        if o not in self._roll_samples:
            self._roll_samples[o] = samples.every(ROLL_SAMPLE_STRIDE)
        coarse = self._roll_samples[o]
        d, j = coarse.nearest(q.reshape(-1, 3), limit)
        d, j = d.reshape(len(R_cands), -1), j.reshape(len(R_cands), -1)
        ok = np.isfinite(d)
        jj = np.where(ok, j, 0)
        r = np.einsum("rnk,rnk->rn", q - coarse.points[jj], coarse.normals[jj])
        n_ok = ok.sum(axis=1)
        rms = np.sqrt(np.where(ok, r * r, 0.0).sum(axis=1) / np.maximum(n_ok, 1))
        rms[n_ok < 0.5 * pts.shape[0]] = np.inf
        k = int(np.argmin(rms))
        return self._own(o, make_transform(R_cands[k], t[k]))

    def _own(self, o: int, T_cam_centred: np.ndarray) -> np.ndarray:
        centre = self.db.centres[o]
        return T_cam_centred @ make_transform(np.eye(3), -centre)

    def samples(self, o: int) -> SurfaceSamples | None:
        """The ICP target of object o (None without its mesh), made once."""
        if o not in self._samples:
            m = self.models[o]
            if m is None:
                return None
            count = self.icp.model_points if self.icp else IcpParams().model_points
            self._samples[o] = SurfaceSamples.of(m.vertices, m.faces, count)
        return self._samples[o]

    def predicted_rows(self, hyps: Sequence[Hypothesis], directions_world: np.ndarray) -> np.ndarray:
        """Database row each hypothesis predicts from each world viewing direction: (H, V)."""
        return self.db.predicted_rows(np.array([h.object_index for h in hyps]),
                                      np.stack([h.R_world_obj for h in hyps]), directions_world)

    def score(self, hypotheses: Sequence[Hypothesis], evidence: DepthEvidence) -> np.ndarray:
        """Cost of one view for each hypothesis: the distance (6) to the database view it predicts
        (or a neighbour of it, the view sphere being discrete), in sigmas."""
        if not hypotheses:
            return np.zeros(0)
        db = self.db
        cam = evidence.T_world_cam[:3, 3]
        R = np.stack([h.R_world_obj for h in hypotheses])
        to_cam = cam - np.stack([h.centre_world for h in hypotheses])
        d_obj = np.einsum("hji,hj->hi", R, to_cam / np.linalg.norm(to_cam, axis=1)[:, None])
        nearest = np.argmax(d_obj @ db.directions.T, axis=1)
        obj = np.array([h.object_index for h in hypotheses])
        _, cand = db.rows_around(obj, nearest)
        # Only the rows asked about: a handful per hypothesis, not the whole database.
        asked, at = np.unique(np.maximum(cand, 0), return_inverse=True)
        cost = np.where(cand >= 0, self.row_costs(evidence, asked)[at.reshape(cand.shape)], np.inf)
        return cost.min(axis=1)

    def pair_energy(self, hypotheses: Sequence[Hypothesis], directions_world: np.ndarray) -> np.ndarray:
        """How far apart the depth signatures of each pair's predicted views are, in sigmas: (H, H, V)."""
        rows = self.predicted_rows(hypotheses, directions_world)  # (H, V)
        P = self.energy_coords[np.maximum(rows, 0)]  # (H, V, k)
        sq = np.einsum("hvk,hvk->hv", P, P)
        cross = np.einsum("hvk,gvk->hgv", P, P)
        # Predictions closer than ENERGY_DEAD_ZONE sigmas are what one database step apart
        # already looks like (equivalent poses of a symmetric object predict neighbouring rows):
        # depth cannot tell them apart, and they must not keep the planner looking.
        d = np.sqrt(np.maximum(sq[:, None, :] + sq[None, :, :] - 2.0 * cross, 0.0)) / self.energy_sigma
        s = self.log_size[np.maximum(rows, 0)]  # (H, V)
        size = np.abs(s[:, None] - s[None]) / self.size_sigma
        E = (np.maximum(d - ENERGY_DEAD_ZONE, 0.0) + np.maximum(size - ENERGY_DEAD_ZONE, 0.0)) * self.energy_unit
        missing = (rows < 0) | ~self.has_depth[np.maximum(rows, 0)]
        E[missing[:, None, :] | missing[None, :, :]] = 0.0
        return E.astype(np.float32)

    def refine(self, model: ObjectModel, T_world_centred: np.ndarray,
               evidence: Sequence[DepthEvidence]) -> tuple[np.ndarray, float, float] | None:
        """Point-to-plane ICP of the mesh against every view's cloud; fits are RMS in metres."""
        if self.icp is None or not evidence:
            return None
        index = self.db.object_names.index(model.name) if model.name in self.db.object_names else None
        samples = self.samples(index) if index is not None and self.models[index] is model else None
        samples = samples or SurfaceSamples.of(model.vertices, model.faces, self.icp.model_points)
        points = np.concatenate([e.points_world for e in evidence])
        return icp_point_to_plane(samples, points, T_world_centred, self.icp)


def _apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]
