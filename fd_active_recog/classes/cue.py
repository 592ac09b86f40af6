"""Method C as a cue of the engine: class hypotheses (a gallery class, its pose latent and its body's
pose in the world), scored on every view by the oriented chamfer cost of the silhouette each
predicts, and told apart by the next best view like object hypotheses.

A view's proposal is the class recognizer's answer (forests, then each class's mesh fitted in
phase and camera, `recognizer.py`). Each fitted class becomes a candidate: the fit's camera
direction d (body frame) says how the body is turned towards the camera, and the silhouette's
size and place in the image say where the body is:

- the body's centre lies on the ray through the silhouette's bounding-box centre, at the view's
  known distance or, failing that, at f * extent / pixels, the extent being the posed mesh's
  height and width seen from d;
- the prior's bodies stand upright (z up, as ROS's world frames are), so the body is turned
  about the world's z until the fit's azimuth faces the camera; the camera's elevation above the
  body is the arm's, not the fit's. Like the paper's and the training's cameras, the view is
  taken upright: the world's up is the image's up.

A hypothesis' cost on a view is its negative log likelihood in the recognizer's units:
-log P_S(class) of that view's shape forest plus the chamfer cost of the silhouette the class's
mesh, posed by the hypothesis' latent, shows from that view's camera direction in the body's
frame, over 2 sigma_fit^2, less the view's best fitted cost (a constant per view, so that the
tracker's per-view cap bounds the excess misfit only). On the view that proposed it, the
chamfer cost is the fit's (the body's upright pose there differs from the fit by the fit's
elevation), so a hypothesis' cost there is the recognizer's own -log posterior up to that
constant. The pair
energy of a direction is the symmetric chamfer cost between the two hypotheses' predicted
silhouettes there, in the same units, less a dead zone that renders two degrees apart already
show.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..active.cue import Cue, Hypothesis, Proposal, View
from ..errors import FdError, ImageError
from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import invert_transform, look_at_rotation, make_transform, rot_z
from ..geometry.viewsphere import ViewSphere, view_sphere_for_count
from ..silhouette.contour import SegmentationParams, extract_contour, half_contrast_region
from .chamfer import OrientedDistanceTransform, edge_orientations, oriented_chamfer
from .fitting import MeshSilhouettes, QuerySilhouette, unit_phase
from .recognizer import ClassRecognizer, hypothesis_view
from .training import RENDER, RENDER_DISTANCE_RADII

# A shape forest's probability below this counts as this (a class it never saw in this view's
# leaves is unlikely, not impossible): at most -log(1e-3) = 6.9 units of cost from P_S.
MIN_SHAPE_PROBABILITY = 1e-3
# The chamfer cost between renders of one body 2 degrees of azimuth apart (64-pixel aligned
# silhouettes, 20 random bodies, poses and cameras): median 0.033, 10th percentile 0.018.
# Predictions closer than that 10th percentile are not told apart.
ENERGY_DEAD_ZONE = 0.018
# Posed bodies kept for scoring and planning (some 1.2 MB each for the human prior), and
# predicted silhouettes with their edges (some 5 kB each at 64 pixels).
MAX_POSED_BODIES = 48
MAX_PREDICTIONS = 8192


@dataclass
class ClassCandidate:
    """A gallery class at a pose in the camera, with the pose latent of its body (a PoseCandidate)."""

    object_index: int
    object: str
    T_cam_obj: np.ndarray  # the body's centred frame in the camera
    latent: dict  # motion, phase, and proposed_by: the proposing view's evidence token


@dataclass
class ClassEvidence:
    """One view as the class cue scores it: the aligned query, its shape-forest P_S, the camera."""

    query: QuerySilhouette
    shape_probabilities: np.ndarray  # (classes,)
    T_world_cam: np.ndarray
    floor: float  # the view's best fitted chamfer cost
    fitted: dict[int, float] = field(default_factory=dict)  # class -> its fitted chamfer cost on this view
    token: int = -1  # marks the candidates this view proposed (their latent's "proposed_by")


@dataclass
class ClassCatalogue:
    """The gallery as the engine's catalogue: classes for objects, body frames centred (a Catalogue)."""

    names: list[str]
    sphere: ViewSphere = field(default_factory=lambda: view_sphere_for_count(80))

    @property
    def object_names(self) -> list[str]:
        """Class names in label order."""
        return list(self.names)

    @property
    def centres(self) -> np.ndarray:
        """The body frames are centred on the bounding box (`origin="centre"`)."""
        return np.zeros((len(self.names), 3))


def image_silhouette(image: np.ndarray, params: SegmentationParams = SegmentationParams()
                     ) -> tuple[np.ndarray | None, dict[str, bool]]:
    """The object's pixels in an image (the silhouette cue's segmentation finds the object, its outline
    is put at half contrast), None when the image shows no usable object, and the segmentation's flags."""
    contour = extract_contour(image, params=params)
    mask = half_contrast_region(image, contour, params) if contour.usable else None
    # Not the filled contour: a silhouette a pixel wider all round than the object classified 5 of
    # 12 rendered bodies against 10 of 12 for the exact one (half_contrast_region gives the edge).
    return (None if mask is None else mask.astype(np.uint8)), contour.flags()


def body_in_world(mask: np.ndarray, camera: CameraIntrinsics, T_world_cam: np.ndarray, vertices: np.ndarray,
                  direction: np.ndarray, distance: float | None = None) -> np.ndarray:
    """T_world_body of an upright body (centred vertices, z up) that the fit sees from `direction`:
    its centre on the ray through the silhouette's box centre, at `distance` or at the depth its
    extent in pixels gives, and turned about world z so that the fit's azimuth faces the camera."""
    ys, xs = np.nonzero(mask)
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()  # pixel centres at whole coordinates
    ray = np.append(camera.normalize(np.array([[(x0 + x1) / 2.0, (y0 + y1) / 2.0]]))[0], 1.0)
    if distance is None:
        # Weak perspective: the box spans the mesh's extent across the view's axes over the depth.
        R_body_view = look_at_rotation(-np.asarray(direction, float))
        width = np.ptp(vertices @ R_body_view[:, 0])
        height = np.ptp(vertices @ R_body_view[:, 1])
        depth = (camera.fx * width + camera.fy * height) / float((x1 - x0 + 1) + (y1 - y0 + 1))
        centre_cam = ray * depth
    else:
        centre_cam = ray / np.linalg.norm(ray) * float(distance)
    T = np.asarray(T_world_cam, float)
    centre = T[:3, :3] @ centre_cam + T[:3, 3]
    # The prior's bodies stand upright: the camera's elevation is the arm's, only the azimuth is the fit's.
    u = T[:3, 3] - centre
    yaw = np.arctan2(u[1], u[0]) - np.arctan2(direction[1], direction[0])
    return make_transform(rot_z(yaw), centre)


class ClassCue(Cue):
    """Method C as a cue: proposals from the class recognizer, chamfer costs of predicted silhouettes."""

    name = "class"

    def __init__(self, recognizer: ClassRecognizer, sigma: float | None = None, family=None,
                 segmentation: SegmentationParams = SegmentationParams()) -> None:
        """`sigma`: the chamfer cost of one unit (the recognizer's fit_sigma by default); `segmentation`:
        how the object is found in an image (the active parameter file's `recognizer.segmentation`)."""
        self.recognizer = recognizer
        self.segmentation = segmentation
        self.model = recognizer.model
        self.names = [c.name for c in self.model.classes]
        self.shapes = [dict(c.shape) for c in self.model.classes]
        self.sigma = float(sigma if sigma is not None else recognizer.params.fit_sigma)
        self._family = family
        self._silhouettes: MeshSilhouettes | None = None
        self._predicted: dict[tuple, tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]] = {}
        self._views = 0  # views proposed so far (their evidence's tokens)

    def catalogue(self) -> ClassCatalogue:
        """The engine's catalogue of this cue's gallery."""
        return ClassCatalogue(self.names)

    @property
    def silhouettes(self) -> MeshSilhouettes:
        """Posed bodies and their aligned renders (the recognizer's prior; loaded on first use)."""
        if self._silhouettes is None:
            from . import priors

            family = self._family or priors.family(self.model.manifest["prior"])
            self._silhouettes = MeshSilhouettes(family, self.model.size, RENDER, RENDER_DISTANCE_RADII)
        return self._silhouettes

    # -- proposals ----------------------------------------------------------------------------
    def propose(self, view: View) -> Proposal:
        """The recognizer's classes of the view's silhouette as candidates; the aligned query as evidence."""
        try:
            if view.mask is not None:
                mask, flags = np.asarray(view.mask) != 0, {}
            else:
                mask, flags = image_silhouette(view.image, self.segmentation)
            if mask is None:  # the segmentation's flags say why: no object, or too small
                return Proposal([], None, flags, None)
            result = self.recognizer.recognize_mask(mask)  # raises for an empty or border-cut silhouette
        except ImageError:
            # The view is no evidence, and its flags say why.
            empty = mask is None or not np.any(mask)
            return Proposal([], None, {**flags, "no_object": empty, "touches_border": not empty}, None)
        m = np.asarray(mask) != 0
        floor = min((f.cost for f in result.fits), default=0.0)
        T_world_cam = np.asarray(view.T_world_cam, float)
        self._views += 1
        evidence = ClassEvidence(result.query, result.shape_probabilities, T_world_cam, floor,
                                 {f.class_index: f.cost for f in result.fits}, self._views)
        candidates = []
        if result.best is not None:
            T_cam_world = invert_transform(T_world_cam)
            for c in result.classes:
                k = self.names.index(c["class"])
                motion, phase, direction = hypothesis_view(self.model, result.best, result.fit, result.fits, k)
                body = self.silhouettes.posed(self.shapes[k], motion, phase)
                T = T_cam_world @ body_in_world(m, view.camera, T_world_cam, body.vertices, direction, view.distance)
                candidates.append(ClassCandidate(k, c["class"], T, {"motion": motion, "phase": float(phase),
                                                                   "proposed_by": evidence.token}))
            self._trim()
        return Proposal(candidates, evidence, {**flags, **result.flags}, m.astype(np.uint8))

    # -- scoring ------------------------------------------------------------------------------
    def _body_direction(self, h: Hypothesis, direction_world: np.ndarray) -> np.ndarray:
        d = h.R_world_obj.T @ np.asarray(direction_world, float)
        return d / np.linalg.norm(d)

    def _latent(self, h: Hypothesis) -> tuple[str, float]:
        if not h.latent:
            raise FdError(f"class hypothesis {h.object!r} has no pose latent (not made by the class cue)")
        return str(h.latent["motion"]), float(h.latent["phase"])

    def predicted(self, h: Hypothesis, direction_world: np.ndarray) -> tuple[np.ndarray, tuple | None]:
        """(aligned silhouette, its edge points and angles or None) that hypothesis h predicts from a
        world direction (object centre towards camera); cached per body and direction."""
        motion, phase = self._latent(h)
        d = self._body_direction(h, direction_world)
        key = (h.object_index, motion, round(unit_phase(phase), 9), *np.round(d, 6))
        hit = self._predicted.get(key)
        if hit is None:
            body = self.silhouettes.posed(self.shapes[h.object_index], motion, phase)
            s = self.silhouettes.aligned(body, d)
            hit = (s, edge_orientations(s) if s.any() else None)
            self._predicted[key] = hit
        return hit

    def _trim(self) -> None:
        # Both caches grow with the episode's hypotheses and directions; bounded (some 5 kB a
        # prediction, 1.2 MB a posed body), refilled on demand.
        if self._silhouettes is not None and len(self._silhouettes) > MAX_POSED_BODIES:
            self._silhouettes.clear()
        if len(self._predicted) > MAX_PREDICTIONS:
            self._predicted.clear()

    def score(self, hypotheses: Sequence[Hypothesis], evidence: ClassEvidence) -> np.ndarray:
        """-log P_S + (OCM - floor)^+ / (2 sigma^2) for each hypothesis: OCM of its prediction, or its
        fit on the view that proposed it."""
        cam = evidence.T_world_cam[:3, 3]
        out = np.empty(len(hypotheses))
        for i, h in enumerate(hypotheses):
            fitted = evidence.fitted.get(h.object_index)
            if fitted is not None and h.latent and h.latent.get("proposed_by") == evidence.token:
                # The view that proposed it fitted its pose and camera there: its cost is the fit's.
                ocm = fitted
            else:
                u = cam - h.centre_world
                s, _ = self.predicted(h, u / np.linalg.norm(u))
                ocm = evidence.query.cost(s) if s.any() else 1.0
            p = max(float(evidence.shape_probabilities[h.object_index]), MIN_SHAPE_PROBABILITY)
            out[i] = -np.log(p) + max(ocm - evidence.floor, 0.0) / (2.0 * self.sigma**2)
        self._trim()
        return out

    def pair_energy(self, hypotheses: Sequence[Hypothesis], directions_world: np.ndarray) -> np.ndarray:
        """(symmetric OCM between the two predictions - dead zone)^+ / (2 sigma^2): (H, H, V)."""
        H, V = len(hypotheses), len(directions_world)
        E = np.zeros((H, H, V), np.float32)
        for v, direction in enumerate(np.asarray(directions_world, float)):
            pred = [self.predicted(h, direction) for h in hypotheses]
            # The distance transforms (160 kB each) live for one direction only.
            odt = [OrientedDistanceTransform.of(s) if e is not None else None for s, e in pred]
            for i in range(H):
                for j in range(i + 1, H):
                    (_, ei), (_, ej) = pred[i], pred[j]
                    if ei is None or ej is None:
                        ocm = 0.0 if (ei is None and ej is None) else 1.0
                    else:
                        ocm = 0.5 * (float(oriented_chamfer(*ej, odt[i])) + float(oriented_chamfer(*ei, odt[j])))
                    E[i, j, v] = E[j, i, v] = max(ocm - ENERGY_DEAD_ZONE, 0.0) / (2.0 * self.sigma**2)
        self._trim()
        return E


def class_posterior(hypotheses: Sequence[Hypothesis]) -> list[dict]:
    """The classes ranked by exp(-cost) of each class's best hypothesis, normalised (`class`, `posterior`)."""
    best: dict[str, float] = {}
    for h in hypotheses:
        best[h.object] = min(best.get(h.object, np.inf), h.cost)
    if not best:
        return []
    names = list(best)
    cost = np.array([best[n] for n in names])
    p = np.exp(-(cost - cost.min()))
    p /= p.sum()
    order = np.argsort(-p, kind="stable")
    return [{"class": names[i], "posterior": round(float(p[i]), 6)} for i in order]
