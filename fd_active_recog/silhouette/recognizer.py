"""Single-view recognition (A.2): image -> ranked candidates with 6-DoF poses, and flags."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..config import params_from_mapping, read_param_block
from ..errors import ConfigError, ImageError
from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import own_from_centred, project_to_rotation, rot_z, rotation_between, rotations_from_z
from ..objects.models import ObjectModel
from ..timing import Timer
from .contour import ContourResult, SegmentationParams, extract_contour, resample_closed
from .database import Database
from .descriptors import fourier_descriptors, modulus_features
from .match import discriminate, identify, pose_search
from .verify import VerifyParams, fit_objects


@dataclass(frozen=True)
class RecognizerParams:
    """Thresholds of single-view recognition; defaults are what `bench/single_view.py` measured."""

    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    use_clusters: bool = True
    epsilon: float = 0.02  # criterion 2, in the 3-modulus space
    identify_ratio: float = 3.0  # keep J_r <= identify_ratio * J_best + identify_floor
    identify_floor: float = 2e-3
    max_pose_candidates: int = 48
    views_per_object: int = 8
    fine_ratio: float = 2.0  # the candidate set: cost <= fine_ratio * cost_best + fine_floor
    fine_floor: float = 1e-3
    size_weight: float = 1.0  # cost added per (log size ratio)^2 when the distance is known
    size_tolerance: float = 0.25  # |log size ratio| beyond this drops the candidate
    refine: bool = True  # interpolate the pose between neighbouring views
    refine_max_angle_deg: float = 30.0
    refine_objects: int = 2  # how many of the best objects get the refinement
    pose_class_deg: float = 20.0  # poses further apart than this count as distinct
    max_candidates: int = 30  # a cap only: fine_ratio defines the set, and 10 cut true objects off it
    verify: VerifyParams = field(default_factory=VerifyParams)  # mesh fits of an ambiguous set's leaders

    def __post_init__(self) -> None:
        if self.identify_ratio < 1 or self.fine_ratio < 1:
            raise ConfigError("identify_ratio and fine_ratio must be >= 1")
        minimum = {"max_pose_candidates": 1, "max_candidates": 1, "views_per_object": 1, "refine_objects": 0}
        for name, low in minimum.items():
            if getattr(self, name) < low:
                raise ConfigError(f"recognizer.{name} must be >= {low}, got {getattr(self, name)}")
        if min(self.epsilon, self.identify_floor, self.fine_floor, self.size_weight) < 0 or self.size_tolerance <= 0:
            raise ConfigError("recognizer: epsilon, the floors and size_weight must be >= 0, size_tolerance > 0")

    @classmethod
    def from_dict(cls, doc: dict | None) -> RecognizerParams:
        """Parameters from a mapping (e.g. the `recognizer` block of a YAML file)."""
        return params_from_mapping(
            cls, doc, "recognizer",
            segmentation=lambda d: params_from_mapping(SegmentationParams, d, "recognizer.segmentation"),
            # `verify: false` is the short form of `verify: {enabled: false}`.
            verify=lambda d: VerifyParams(enabled=d) if isinstance(d, bool)
            else params_from_mapping(VerifyParams, d, "recognizer.verify"))

    @classmethod
    def from_file(cls, path: str | Path | None) -> RecognizerParams:
        """From a YAML file (its `recognizer:` block, or a bare mapping); the defaults for None."""
        return cls.from_dict(read_param_block(path, "recognizer")) if path else cls()


@dataclass
class Candidate:
    """One database view that explains the scene silhouette, with the pose it implies."""

    object: str
    object_index: int
    view: int
    score: float  # normalised fine similarity f_r / |Zh|^2 (0 = perfect)
    cost: float  # score plus the size penalty: the ranking key
    J: float  # normalised identification residual (8)
    lambda_: float  # scale: scene size over database size in normalised image coordinates
    phi: float  # in-plane rotation, radians
    delta: float  # start-point shift, samples
    size_ratio: float | None  # measured over expected size when the distance is known
    T_cam_obj: np.ndarray  # 4x4 pose of the object's own frame in the camera optical frame
    iou: float | None = None  # overlap of the mesh fitted to the scene silhouette, when verified

    def to_json(self) -> dict:
        """JSON-ready mapping."""
        return {
            "object": self.object,
            "view": self.view,
            "score": self.score,
            "cost": self.cost,
            "J": self.J,
            "lambda": self.lambda_,
            "phi_deg": float(np.degrees(self.phi)),
            "delta": self.delta,
            "size_ratio": self.size_ratio,
            "distance": float(np.linalg.norm(self.T_cam_obj[:3, 3])),
            "iou": self.iou,
            "pose": {"matrix": self.T_cam_obj.tolist()},
        }


@dataclass
class ViewResult:
    """Everything one image gave: candidates (ranked, best first), flags and stage timings."""

    candidates: list[Candidate]
    flags: dict[str, bool]
    ambiguous: bool
    timings_ms: dict[str, float]
    contour: ContourResult | None = None
    scene: SceneContour | None = None  # the scene contour in its virtual camera, for later views
    error: str | None = None
    verified: bool = False  # candidates ranked by the overlap of their meshes' fits (see verify.py)

    @property
    def objects(self) -> list[str]:
        """Distinct objects in the candidate set, best first."""
        return list(dict.fromkeys(c.object for c in self.candidates))

    def to_json(self) -> dict:
        """JSON-ready mapping (one line of `fd-active-recog recognize`)."""
        return {
            "candidates": [c.to_json() for c in self.candidates],
            "objects": self.objects,
            "ambiguous": self.ambiguous,
            "flags": self.flags,
            "error": self.error,
            "verified": self.verified,
            "timings_ms": self.timings_ms,
        }


@dataclass
class SceneContour:
    """A scene contour expressed in a virtual camera that looks straight at it."""

    Z: np.ndarray  # full spectrum (N,)
    R_cam_vcam: np.ndarray  # rotation of the virtual camera in the real camera frame


def scene_contour(polygon_px: np.ndarray, camera: CameraIntrinsics, n: int) -> SceneContour:
    """Undistort and normalise the contour, turn it into a camera aimed at its centroid, resample.

    Database silhouettes were rendered with the object on the optical axis; rotating the rays
    so that the silhouette sits on the axis removes the perspective skew of off-centre objects.
    """
    xy = camera.normalize(polygon_px)
    mx, my = np.ones(len(xy)) @ xy / len(xy)  # a matrix product: numpy's axis-0 mean is ~7x slower
    R_cam_vcam = rotation_between(np.array([0.0, 0.0, 1.0]), np.array([mx, my, 1.0]))
    v = xy @ R_cam_vcam[:2] + R_cam_vcam[2]  # R_vcam_cam @ (x, y, 1), row-wise
    xy_v = v[:, :2] / v[:, 2:3]
    return SceneContour(fourier_descriptors(resample_closed(xy_v, n)), R_cam_vcam)


def full_search_params(params: RecognizerParams) -> RecognizerParams:
    """The search a verified view gets: the whole database (no clusters), twice the views per
    object and twice the pose candidates, no verification of its own."""
    return replace(params, use_clusters=False, views_per_object=2 * params.views_per_object,
                   max_pose_candidates=2 * params.max_pose_candidates, verify=replace(params.verify, enabled=False))


class SingleViewRecognizer:
    """Recognises one image against a database; stateless between calls."""

    def __init__(
        self, db: Database, params: RecognizerParams = RecognizerParams(),
        models: list[ObjectModel | None] | None = None,
    ) -> None:
        """`models` (the meshes in database order, None where one is missing) turn on the
        verification of ambiguous sets."""
        self.db = db
        self.params = params
        if models is not None and (len(models) != len(db.object_names) or any(
                m is not None and m.name != name for m, name in zip(models, db.object_names, strict=False))):
            raise ConfigError("the models given for verification are not the database's objects in its order")
        self.models = models
        if models is not None and params.verify.enabled:
            for m in models:
                if m is not None:
                    m.prepare_renders()  # now, not in a verified view's time
        # Verified views are searched again over the whole database, with twice the views per
        # object: the clusters and the per-object cap of the quick search now and then leave out
        # the true object, which no fit can then bring back.
        v = params.verify
        self._full_search = SingleViewRecognizer(db, full_search_params(params)) \
            if models is not None and v.enabled and v.full_search else None
        self.k_index = db.k_index
        self.R_dbcam_obj = np.transpose(db.view_rotations(), (0, 2, 1))  # (V, 3, 3)
        self.distance = db.distances
        self.centres = db.centres

    def recognize(
        self, image: np.ndarray, camera: CameraIntrinsics, distance: float | None = None
    ) -> ViewResult:
        """Candidates for one camera image; `distance` (camera to object centre, m) enables the size cue."""
        timer = Timer()
        mismatch = camera.size_mismatch(np.shape(image))
        if mismatch:
            raise ImageError(mismatch)
        contour = extract_contour(image, self.db.n_samples, self.params.segmentation)
        timer.lap("contour")
        if not contour.usable:
            reason = "no object in view" if contour.no_object else "object too small"
            return ViewResult([], contour.flags(), False, timer.done(), contour, error=reason)
        result = self.recognize_contour(contour.polygon, camera, distance, timer)
        if self._needs_verification(result):
            if self._full_search is not None:
                full = self._full_search.recognize_contour(contour.polygon, camera, distance)
                if self._have_meshes(full.candidates):
                    result.candidates, result.ambiguous = full.candidates, full.ambiguous
            self._verify(result, contour.region, camera, distance)
            timer.lap("verify")
            result.timings_ms = timer.done()
        result.flags = contour.flags()
        result.contour = contour
        return result

    def _needs_verification(self, result: ViewResult) -> bool:
        """True when the meshes are at hand and another object's cost is close to the best one's."""
        v = self.params.verify
        if self.models is None or not v.enabled or len(result.objects) < 2:
            return False
        best = result.candidates[0]
        runner_up = next(c for c in result.candidates if c.object_index != best.object_index)
        return self._have_meshes(result.candidates) and runner_up.cost <= v.cost_ratio * best.cost

    def _have_meshes(self, candidates: list[Candidate]) -> bool:
        # Fits are compared with each other, so every object that would be fitted needs its mesh.
        leading = list(dict.fromkeys(c.object_index for c in candidates))[: self.params.verify.objects]
        return bool(leading) and all(self.models[i] is not None for i in leading)

    def _verify(self, result: ViewResult, mask: np.ndarray, camera: CameraIntrinsics, distance: float | None) -> None:
        """Re-rank the candidate set by the fits of its leading objects' meshes, in place.

        Fitted objects come first, best overlap first, each led by the candidate whose pose
        started the fit (now carrying the fitted pose), its other candidates in their old order;
        the rest follow unchanged. Only the recognised contour's region is fitted: other blobs
        of the segmentation would count against every fit.
        """
        by_object: dict[int, list[Candidate]] = {}
        for c in result.candidates:
            by_object.setdefault(c.object_index, []).append(c)
        fits = fit_objects([(i, [c.T_cam_obj for c in cs]) for i, cs in by_object.items()], mask, camera,
                           self.models, distance, self.params.verify)
        ranked: list[Candidate] = []
        for fit in fits:
            group = by_object.pop(fit.object_index)
            # The candidate whose pose started the fit leads its object and carries the fitted pose.
            seed = group.pop(fit.start)
            seed.T_cam_obj, seed.iou = fit.T_cam_obj, fit.iou
            ranked += [seed, *group]
        result.candidates = ranked + [c for cs in by_object.values() for c in cs]
        result.verified = True

    def recognize_contour(
        self,
        polygon_px: np.ndarray,
        camera: CameraIntrinsics,
        distance: float | None = None,
        timer: Timer | None = None,
    ) -> ViewResult:
        """Candidates for an already extracted contour polygon (pixels)."""
        timer = timer or Timer()
        p, db = self.params, self.db
        scene = scene_contour(polygon_px, camera, db.n_samples)
        Zh = scene.Z[self.k_index]
        moduli = np.abs(Zh)
        timer.lap("descriptors")

        spans = self._working_subspace(moduli)
        rows = np.concatenate([np.arange(a, b) for a, b in spans])
        timer.lap("discrimination")

        J, lam_norm = identify(moduli, [db.unit_moduli[a:b] for a, b in spans])
        rank_by = J
        if distance is not None:
            # Size check on the moduli's lambda (7) before any pose work, and the same size
            # penalty as the pose stage's in the ranking: ranked by shape alone, views of the
            # wrong size (a short prism seen closer) can fill the pose step and leave the true
            # object out.
            lam_r = lam_norm / np.sqrt(db.energy[rows])
            log_size = np.log(lam_r * distance / self.distance[db.view_object[rows]])
            plausible = np.abs(log_size) <= p.size_tolerance
            rows, J = rows[plausible], J[plausible]
            rank_by = J + p.size_weight * log_size[plausible] ** 2
            if len(rows) == 0:
                timer.lap("identification")
                return ViewResult([], {}, False, timer.done(), scene=scene, error="no object of a plausible size")
        limit = p.identify_ratio * rank_by.min() + p.identify_floor
        pick = np.nonzero(rank_by <= limit)[0]
        pick = pick[np.argsort(rank_by[pick])]
        pick = self._diverse(pick, db.view_object[rows[pick]])
        cand_rows, cand_J = rows[pick], J[pick]
        timer.lap("identification")

        energy_Z = float(moduli @ moduli)
        delta, q, f = pose_search(Zh, db.S[cand_rows], self.k_index, db.n_samples, db.energy[cand_rows], energy_Z)
        lam = np.abs(q)
        obj = db.view_object[cand_rows]
        cost = f.copy()
        size_ratio = None
        if distance is not None:
            size_ratio = lam * distance / self.distance[obj]
            log_ratio = np.log(size_ratio)
            cost = cost + p.size_weight * log_ratio**2
            cost[np.abs(log_ratio) > p.size_tolerance] = np.inf
        order = np.argsort(cost)
        finite = np.isfinite(cost[order])
        order = order[finite]
        if len(order) == 0:
            timer.lap("pose")
            return ViewResult([], {}, False, timer.done(), scene=scene, error="no candidate of a plausible size")
        keep = cost[order] <= p.fine_ratio * cost[order[0]] + p.fine_floor
        order = order[keep][: p.max_candidates]
        timer.lap("pose")

        rows_out = cand_rows[order]
        q_out = q[order]
        R_vcam_obj = rot_z(np.angle(q_out)) @ self.R_dbcam_obj[db.view_index[rows_out]]
        lam_out = lam[order].astype(np.float64)
        centre_out = scene.Z[0] / db.n_samples - q_out * db.centroid[rows_out]
        if p.refine:
            # The best view of each of the leading objects is blended with its neighbours.
            _, first = np.unique(obj[order], return_index=True)
            self._refine(np.sort(first)[: p.refine_objects], rows_out, f[order], Zh, energy_Z, scene, R_vcam_obj,
                         lam_out, centre_out)
        T = self._poses(scene.R_cam_vcam, R_vcam_obj, lam_out, centre_out, obj[order])
        names = db.object_names
        # One conversion per array, then plain Python: per-element float() on numpy scalars is slower.
        obj_l, view_l = obj[order].tolist(), db.view_index[rows_out].tolist()
        f_l, cost_l, J_l, lam_l = f[order].tolist(), cost[order].tolist(), cand_J[order].tolist(), lam_out.tolist()
        phi_l, delta_l = np.angle(q_out).tolist(), delta[order].tolist()
        size_l = [None] * len(order) if size_ratio is None else size_ratio[order].tolist()
        candidates = [
            Candidate(names[obj_l[j]], obj_l[j], view_l[j], f_l[j], cost_l[j], J_l[j], lam_l[j], phi_l[j], delta_l[j],
                      size_l[j], T[j])
            for j in range(len(order))
        ]
        timer.lap("refine")
        return ViewResult(candidates, {}, self._ambiguous(candidates), timer.done(), scene=scene)

    def _diverse(self, ranked: np.ndarray, objects: np.ndarray) -> np.ndarray:
        """Best-first candidates, at most `views_per_object` per object, `max_pose_candidates` in all.

        Without the per-object cap one object with many similar views (a sphere) would crowd
        every other object out of the pose step.
        """
        p = self.params
        order = np.argsort(objects, kind="stable")
        sorted_obj = objects[order]
        first = np.searchsorted(sorted_obj, sorted_obj, side="left")
        rank = np.empty(len(objects), dtype=np.int64)
        rank[order] = np.arange(len(objects)) - first
        return ranked[rank < p.views_per_object][: p.max_pose_candidates]

    def _working_subspace(self, moduli: np.ndarray) -> list[tuple[int, int]]:
        """Row spans [a, b) of the kept clusters (views are stored sorted by cluster), adjacent
        clusters joined, so that identification reads slices of the database rather than copies."""
        db, p = self.db, self.params
        if not p.use_clusters or len(db.prototypes) <= 1:
            return [(0, len(db.view_object))]
        kept = discriminate(modulus_features(moduli), db.prototypes, db.radii, p.epsilon)
        spans: list[tuple[int, int]] = []
        for a, b in zip(db.cluster_start[kept].tolist(), db.cluster_start[kept + 1].tolist(), strict=True):
            if spans and spans[-1][1] == a:
                spans[-1] = (spans[-1][0], b)
            elif b > a:
                spans.append((a, b))
        return spans or [(0, 0)]

    def _refine(
        self,
        picks: np.ndarray,
        rows: np.ndarray,
        f0: np.ndarray,
        Zh: np.ndarray,
        energy_Z: float,
        scene: SceneContour,
        R: np.ndarray,
        lam: np.ndarray,
        centre: np.ndarray,
    ) -> None:
        """Blend the poses of candidates `picks` with their view-sphere neighbours, in place.

        Each neighbouring database view gives its own pose estimate; their likelihood-weighted
        rotation mean interpolates between the discrete viewpoints. Neighbours whose pose lands
        far away (symmetric objects choosing another start point) are left out. One pose search
        covers the neighbours of every pick.
        """
        db = self.db
        owner_rows = rows[picks]
        o = db.view_object[owner_rows]
        nb = db.neighbours[db.view_index[owner_rows]]  # (p, M), -1 padded
        nb_rows = np.where(nb >= 0, db.lookup[o[:, None], np.maximum(nb, 0)], -1)
        owner, slot = np.nonzero(nb_rows >= 0)
        if len(owner) == 0:
            return
        all_rows = nb_rows[owner, slot]
        _, q_all, f_all = pose_search(Zh, db.S[all_rows], self.k_index, db.n_samples, db.energy[all_rows], energy_Z)
        R_all = rot_z(np.angle(q_all)) @ self.R_dbcam_obj[db.view_index[all_rows]]
        cent_all = scene.Z[0] / db.n_samples - q_all * db.centroid[all_rows]
        j = picks[owner]
        cos = (np.einsum("nij,nij->n", R[j], R_all) - 1.0) / 2.0
        # Inverse-residual weights: a neighbour that fits as well as the best counts as much.
        # Neighbours far away in pose, or fitting much worse than the pick, count for nothing.
        use = (cos > np.cos(np.radians(self.params.refine_max_angle_deg))) & (f_all <= 2.0 * f0[j] + 1e-6)
        w_nb = np.where(use, 1.0 / np.maximum(f_all, 1e-9), 0.0)
        w_pick = 1.0 / np.maximum(f0[picks], 1e-9)
        n_picks = len(picks)
        total = w_pick + np.bincount(owner, w_nb, minlength=n_picks)
        blended = np.bincount(owner, use, minlength=n_picks) > 0
        if not blended.any():
            return
        lam_sum = w_pick * lam[picks] + np.bincount(owner, w_nb * np.abs(q_all), minlength=n_picks)
        cent_sum = w_pick * centre[picks] + (np.bincount(owner, w_nb * cent_all.real, minlength=n_picks)
                                            + 1j * np.bincount(owner, w_nb * cent_all.imag, minlength=n_picks))
        M = w_pick[:, None, None] * R[picks]
        np.add.at(M, owner, w_nb[:, None, None] * R_all)
        # One batched projection: the weighted chordal mean of each pick's rotations.
        keep = picks[blended]
        R[keep] = project_to_rotation(M[blended] / total[blended, None, None])
        lam[keep] = (lam_sum / total)[blended]
        centre[keep] = (cent_sum / total)[blended]

    def _poses(
        self, R_cam_vcam: np.ndarray, R_vcam_obj: np.ndarray, lam: np.ndarray, centre: np.ndarray, obj: np.ndarray
    ) -> np.ndarray:
        """T_cam_obj (m, 4, 4) of the objects' own frames from rotation, scale and image position (11).

        The database view was seen by a camera aimed at the object centre, so each rotation is
        composed in the frame of a camera aimed at the estimated centre, not at the contour.
        """
        depth = self.distance[obj] / lam
        rays = np.column_stack([centre.real, centre.imag, np.ones(len(centre))])
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        R_vcam_lcam = rotations_from_z(rays)
        R = R_cam_vcam @ R_vcam_lcam @ R_vcam_obj
        t = (depth[:, None] * rays) @ R_cam_vcam.T
        T_cam_centred = np.zeros((len(obj), 4, 4))
        T_cam_centred[:, 3, 3] = 1.0
        T_cam_centred[:, :3, :3] = R
        T_cam_centred[:, :3, 3] = t
        return own_from_centred(T_cam_centred, self.centres[obj])

    def _ambiguous(self, candidates: list[Candidate]) -> bool:
        if len({c.object for c in candidates}) > 1:
            return True
        if len(candidates) <= 1:
            return False
        R = np.stack([c.T_cam_obj[:3, :3] for c in candidates])
        cos = (np.einsum("ij,nij->n", R[0], R[1:]) - 1.0) / 2.0
        return bool((cos < np.cos(np.radians(self.params.pose_class_deg))).any())

