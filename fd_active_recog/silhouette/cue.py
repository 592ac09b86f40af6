"""The silhouette cue: method A's single-view recognition, per-view hypothesis costs (9)-(11) at
the predicted in-plane rotation, Fourier energy (16) between predictions, and the 6-DoF
silhouette refinement, behind the engine's cue interface."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..active.cue import Cue, Hypothesis, Proposal, SegmentationCheck, View
from ..active.hypotheses import HypothesisParams
from ..geometry.frames import (
    chordal_mean,
    invert_transform,
    make_transform,
    rot_z,
    rotation_between,
    rotations_from_z,
    twist,
)
from ..objects.models import ObjectModel
from .database import Database
from .match import constrained_fit, pose_search
from .recognizer import RecognizerParams, SceneContour, SingleViewRecognizer, ViewResult
from .refine import ObservedView, RefineParams, refine_pose
from .verify import MomentMatchedFit, touches_border, undistorted_mask


@dataclass
class SilhouetteEvidence:
    """One view as the silhouette cue keeps it: the scene contour (in a camera aimed at it), its
    kept spectrum, and the silhouette with its camera and camera pose (for refinement too)."""

    scene: SceneContour
    Zh: np.ndarray
    seen: ObservedView

    @property
    def T_world_cam(self) -> np.ndarray:
        """Where the camera was."""
        return self.seen.T_world_cam


def pair_energy(moduli: np.ndarray, n: int) -> np.ndarray:
    """Fourier energy (16) between every pair of predictions: moduli (H, V, 2K) -> (H, H, V)."""
    moduli = moduli.astype(np.float32, copy=False)
    sq = np.einsum("hvk,hvk->hv", moduli, moduli)
    cross = np.einsum("hvk,gvk->hgv", moduli, moduli)
    return np.maximum(sq[:, None, :] + sq[None, :, :] - 2.0 * cross, 0.0) / n


class SilhouetteCue(Cue):
    """Method A as a cue: proposals from single-view recognition (A.2), each hypothesis scored on
    a view by (9)-(11) at the rotation, scale and image position it predicts, energy (16)
    between the predicted views of two hypotheses, and the 6-DoF silhouette refinement."""

    name = "silhouette"

    def __init__(self, db: Database, recognizer: RecognizerParams = RecognizerParams(),
                 costs: HypothesisParams = HypothesisParams(), refine: RefineParams | None = RefineParams()) -> None:
        """`costs` holds the sigmas of the per-view cost; `refine` None turns the final refinement off."""
        self.db = db
        self.params = costs
        self.refine_params = refine
        self.recognizer = SingleViewRecognizer(db, recognizer)
        self.R_dbcam_obj = self.recognizer.R_dbcam_obj  # (V, 3, 3)
        self.distance = db.distances

    def propose(self, view: View) -> Proposal:
        """Single-view candidates of the image; the scene contour as this view's evidence."""
        return self.proposal_of(self.recognizer.recognize(view.image, view.camera, view.distance), view)

    def proposal_of(self, single: ViewResult, view: View) -> Proposal:
        """The proposal of a view some single-view recognizer of this database has already recognised."""
        # The object's region alone: the other blobs of the segmentation are not the object, for
        # the refinement, the segmentation check and the depth cue's cloud alike.
        mask = None if single.contour is None else single.contour.region
        evidence = None
        if single.scene is not None:  # set whenever the image gave a usable contour
            scene = single.scene
            evidence = SilhouetteEvidence(scene, scene.Z[self.db.k_index],
                                          ObservedView(mask, view.camera, np.asarray(view.T_world_cam, float)))
        return Proposal(single.candidates, evidence, single.flags, mask)

    def predicted_rows(self, hyps: Sequence[Hypothesis], directions_world: np.ndarray) -> np.ndarray:
        """Database row each hypothesis predicts from each world viewing direction: (H, V)."""
        return self.db.predicted_rows(np.array([h.object_index for h in hyps]),
                                      np.stack([h.R_world_obj for h in hyps]), directions_world)

    def score(self, hyps: Sequence[Hypothesis], evidence: SilhouetteEvidence) -> np.ndarray:
        """Cost of one view for each hypothesis: silhouette misfit at the predicted rotation,
        scale misfit and image-position misfit, in units of their sigmas."""
        if not hyps:
            return np.zeros(0)
        p, db = self.params, self.db
        T_cam_world = invert_transform(evidence.T_world_cam)
        cam_pos = evidence.T_world_cam[:3, 3]
        R = np.stack([h.R_world_obj for h in hyps])
        c = np.stack([h.centre_world for h in hyps])
        obj = np.array([h.object_index for h in hyps])
        to_cam = cam_pos - c
        dist = np.linalg.norm(to_cam, axis=1)
        d_obj = np.einsum("hji,hj->hi", R, to_cam / dist[:, None])
        nearest = np.argmax(d_obj @ db.directions.T, axis=1)
        views, rows = db.rows_around(obj, nearest)  # (H, M)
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
        _, lam, f = constrained_fit(evidence.Zh, db.S[flat_rows], phi[valid], db.k_index, db.n_samples)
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
        centre_v = evidence.scene.Z[0] / db.n_samples - q * db.centroid[np.maximum(row_best, 0)]
        ray_v = np.column_stack([centre_v.real, centre_v.imag, np.ones(len(hyps))])
        ray_cam = ray_v @ evidence.scene.R_cam_vcam.T
        cos = np.einsum("hi,hi->h", ray_cam / np.linalg.norm(ray_cam, axis=1)[:, None],
                        p_cam / np.linalg.norm(p_cam, axis=1)[:, None])
        angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        cost = f_best / p.sigma_f + scale_cost + (angle / p.sigma_position_deg) ** 2
        return cost

    def estimate(self, hyps: Sequence[Hypothesis], evidence: SilhouetteEvidence) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each hypothesis' own pose from this view: a free pose fit (9)-(11) on the database
        views it predicts (nearest and neighbours), blended by fit, in world coordinates."""
        if not hyps:
            return []
        db = self.db
        T_world_cam = evidence.T_world_cam
        cam_pos = T_world_cam[:3, 3]
        R = np.stack([h.R_world_obj for h in hyps])
        c = np.stack([h.centre_world for h in hyps])
        obj = np.array([h.object_index for h in hyps])
        to_cam = cam_pos - c
        d_obj = np.einsum("hji,hj->hi", R, to_cam / np.linalg.norm(to_cam, axis=1)[:, None])
        nearest = np.argmax(d_obj @ db.directions.T, axis=1)
        views, rows = db.rows_around(obj, nearest)  # (H, M)
        valid = rows >= 0
        _, q_flat, f_flat = pose_search(evidence.Zh, db.S[rows[valid]], db.k_index, db.n_samples)
        F = np.full(rows.shape, np.inf)
        Q = np.ones(rows.shape, complex)
        F[valid], Q[valid] = f_flat, q_flat
        out = []
        for h, f, q, v, r in zip(hyps, F, Q, views, rows, strict=True):
            b = int(np.argmin(f))
            centre_v = evidence.scene.Z[0] / db.n_samples - q[b] * db.centroid[r[b]]
            ray = np.array([centre_v.real, centre_v.imag, 1.0])
            ray /= np.linalg.norm(ray)
            R_cam_lcam = evidence.scene.R_cam_vcam @ rotation_between(np.array([0.0, 0.0, 1.0]), ray)
            ok = np.isfinite(f)
            R_world = T_world_cam[:3, :3] @ R_cam_lcam @ rot_z(np.angle(q[ok])) @ self.R_dbcam_obj[v[ok]]
            w = np.where(f[ok] <= 2.0 * f[b] + 1e-6, 1.0 / np.maximum(f[ok], 1e-9), 0.0)
            depth = self.distance[h.object_index] / abs(q[b])
            centre = cam_pos + T_world_cam[:3, :3] @ (evidence.scene.R_cam_vcam @ (depth * ray))
            out.append((chordal_mean(R_world, w / w.sum()), centre))
        return out

    def pair_energy(self, hypotheses: Sequence[Hypothesis], directions_world: np.ndarray) -> np.ndarray:
        """Energy (16) between the views each pair of hypotheses predicts from each direction."""
        rows = self.predicted_rows(hypotheses, directions_world)
        return pair_energy(self.db.unit_moduli[rows], self.db.n_samples)

    def agreement(self, hypotheses: Sequence[Hypothesis], evidence: SilhouetteEvidence,
                  models: Sequence[ObjectModel | None], params: SegmentationCheck) -> float | None:
        """`region_agreement` of the view's region."""
        return region_agreement(evidence.seen, hypotheses, models, params)

    def refine(self, model: ObjectModel, T_world_centred: np.ndarray,
               evidence: Sequence[SilhouetteEvidence]) -> tuple[np.ndarray, float, float] | None:
        """The 6-DoF pattern search on every view's silhouette (see `refine.refine_pose`)."""
        if self.refine_params is None or not evidence:
            return None
        return refine_pose(model.silhouette_mesh, T_world_centred, [e.seen for e in evidence], self.refine_params)


def region_agreement(seen: ObservedView, hypotheses: Sequence[Hypothesis], models: Sequence[ObjectModel | None],
                     params: SegmentationCheck) -> float | None:
    """The best overlap of a view's object region with the silhouette a leading hypothesis predicts
    from the camera pose, that prediction moved onto the region's centroid and area; 0 for a
    prediction the region lies far from, differs from in area by more than the limits, or that
    stays clear of the image border while the region reaches it. None without predictions."""
    mask = undistorted_mask(seen.mask, seen.camera)
    cut = touches_border(seen.mask)
    fits: dict[int, MomentMatchedFit] = {}  # one per object: each holds the region's moments
    best = None
    for h in hypotheses[: params.hypotheses]:
        model = models[h.object_index] if h.object_index < len(models) else None
        if model is None:
            continue
        if h.object_index not in fits:
            fits[h.object_index] = MomentMatchedFit(model, mask, seen.camera, cut_by_border=cut)
        fit = fits[h.object_index]
        T_cam_centred = seen.T_cam_world @ make_transform(h.R_world_obj, h.centre_world)
        predicted = fit.silhouette(T_cam_centred)
        if predicted.area == 0:
            continue  # predicted out of view: this hypothesis says nothing about the region
        p_area, p_centroid = predicted.moments()
        radius = np.sqrt(p_area / np.pi)
        plausible = (np.linalg.norm(fit.centroid - p_centroid) <= params.max_offset * radius
                     and 1 / params.max_area_ratio <= fit.area / p_area <= params.max_area_ratio
                     and not (cut and not predicted.touches_border()))
        overlap = fit.iou(fit.matched(T_cam_centred, predicted)) if plausible else 0.0
        best = overlap if best is None else max(best, overlap)
    return best
