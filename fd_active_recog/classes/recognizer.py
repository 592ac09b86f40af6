"""Method C's inference (1)-(6): forest candidates, verified by oriented chamfer matching.

The query silhouette is aligned as the training silhouettes were and described by the same
rectangle pairs. F_S, F_A and F_C give distributions over the gallery classes, the poses and
the cameras; their candidates are the labels of weight at least `min_weight` (at least the most
likely one, at most `max_candidates` each). Every (class, pose, camera) combination is verified
by the likelihood of the query under that combination's projected mesh silhouette, the paper's
(5) L = exp(-OCM / (2 sigma^2)), with OCM the symmetric oriented chamfer cost (8 orientation
channels, Shotton et al.'s truncated and normalised form, in [0, 1]) between the aligned
silhouettes. The posterior of a class is proportional to
P_S(class) * sum over its verified combinations of P_A(pose) P_C(camera) L; the best
combination's mesh is the reconstruction.

With the fit on (`FitParams.enabled`, the default), the best combination only starts a search:
every class's mesh is fitted to the query in pose and camera (`fitting.py`), and the posterior
is P_S(class) * exp(-OCM_fit / (2 sigma_fit^2)) at each class's fit, normalised over the classes
fitted; the best fit gives the shape, the pose, the camera and the reconstruction.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, ImageError
from .chamfer import chamfer_likelihood
from .features import align_silhouette, features, integral_images
from .fitting import (
    ALIGNED_THRESHOLD,
    ClassFitter,
    Fit,
    FitParams,
    MeshSilhouettes,
    QuerySilhouette,
    azimuth_elevation,
)
from .training import RENDER, RENDER_DISTANCE_RADII, ClassModel


@dataclass(frozen=True)
class ClassRecognizerParams:
    """Candidate selection and the verification's likelihood scale."""

    min_weight: float = 0.05  # the paper's cut for forest candidates
    max_candidates: int = 5  # per forest
    chamfer_sigma: float = 0.1  # of the [0, 1] chamfer cost: 0.02 more cost is one e-fold less likelihood
    # At fitted poses the classes' costs lie within a few hundredths of each other: 0.0018 more
    # cost is one e-fold (chosen on validation queries of other seeds than the benchmark's).
    fit_sigma: float = 0.03
    fit: FitParams = field(default_factory=FitParams)


@dataclass
class ClassResult:
    """One query's answer."""

    classes: list[dict]  # ranked: class, posterior
    shape: dict[str, float] | None
    pose: dict | None  # motion, phase
    camera: dict | None  # azimuth_deg, elevation_deg of the best camera
    best: tuple[int, int, int] | None  # (class, pose, camera) labels of the best combination
    timings_ms: dict[str, float] = field(default_factory=dict)
    combinations: int = 0  # (class, pose, camera) combinations verified
    flags: dict[str, bool] = field(default_factory=dict)
    error: str | None = None
    fit: Fit | None = None  # the winning class's fitted pose and camera (None without the fit)
    fits: list[Fit] = field(default_factory=list)  # every fitted class's fit
    fit_error: str | None = None  # why the fit was skipped (the prior's assets missing): grid-only answer
    # For later views (the engine's class cue): the aligned query and the shape forest's P_S.
    query: QuerySilhouette | None = field(default=None, repr=False)
    shape_probabilities: np.ndarray | None = field(default=None, repr=False)

    def to_json(self) -> dict:
        """JSON-ready mapping (one line of `classes recognize`)."""
        return {"classes": self.classes, "shape": self.shape, "pose": self.pose, "camera": self.camera,
                "combinations": self.combinations, "flags": self.flags, "error": self.error,
                "fit_error": self.fit_error, "timings_ms": self.timings_ms}


def _candidates(p: np.ndarray, params: ClassRecognizerParams) -> np.ndarray:
    order = np.argsort(-p, kind="stable")[: params.max_candidates]
    keep = order[p[order] >= params.min_weight]
    return keep if len(keep) else order[:1]


def hypothesis_view(model: ClassModel, best: tuple[int, int, int], fit: Fit | None, fits: list[Fit],
                    class_index: int) -> tuple[str, float, np.ndarray]:
    """(motion, phase, first camera direction) at which a class is hypothesised: its own fit, else the
    winner's fit, else the best template combination's pose and camera."""
    own = next((f for f in fits if f.class_index == class_index), fit)
    if own is not None:
        return own.motion, own.phase, own.direction
    motion, phase = model.poses[best[1]]
    return motion, phase, model.directions[best[2]]


def check_silhouette(mask: np.ndarray) -> np.ndarray:
    """A binary silhouette fit for recognition; an ImageError for an empty or border-cut one."""
    m = np.asarray(mask) != 0
    if m.ndim != 2 or not m.any():
        raise ImageError("the silhouette is empty (no object found)")
    if m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any():
        raise ImageError("the silhouette touches the image border: the object is cut off, its class cannot be told")
    return m


class ClassRecognizer:
    """Recognises the class of one silhouette with a trained ClassModel (one query at a time: a lock
    serialises callers, since the fit's mesh cache and the prior's shape cache are per instance)."""

    def __init__(self, model: ClassModel, params: ClassRecognizerParams = ClassRecognizerParams(),
                 family=None) -> None:
        self.model = model
        self.params = params
        self.gallery = model.classes
        self.poses = model.poses
        self._family = family
        self._fitter: ClassFitter | None = None
        self._fit_error: str | None = None
        self._lock = threading.Lock()

    def fitter(self) -> ClassFitter:
        """The pose-and-camera fitter of this model's prior (built on first use)."""
        if self._fitter is None:
            from . import priors

            family = self._family or priors.family(self.model.manifest["prior"])
            motions = [m for m, _ in self.poses]
            self._fitter = ClassFitter(MeshSilhouettes(family, self.model.size, RENDER, RENDER_DISTANCE_RADII),
                                       [dict(c.shape) for c in self.gallery],
                                       max(motions.count(m) for m in set(motions)), len(self.model.directions),
                                       self.params.fit)
        return self._fitter

    def probabilities(self, aligned: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """P_S, P_A, P_C of one aligned silhouette."""
        X = features(integral_images(aligned[None].astype(np.float32), np.float32), self.model.pairs)
        return (self.model.forest_shape.predict_proba(X)[0], self.model.forest_pose.predict_proba(X)[0],
                self.model.forest_camera.predict_proba(X)[0])

    def recognize_mask(self, mask: np.ndarray) -> ClassResult:
        """Class posterior (6) of a binary silhouette, with the best shape, pose and camera."""
        with self._lock:
            return self._recognize(mask)

    def _available_fitter(self) -> ClassFitter | None:
        """The fitter, or None (with the reason kept) when the model's prior cannot be loaded."""
        if self._fitter is None and self._fit_error is None:
            try:
                self.fitter()
            except ConfigError as exc:  # e.g. the MakeHuman assets are not installed
                self._fit_error = f"the fit needs the {self.model.manifest.get('prior')!r} prior: {exc}"
        return self._fitter

    def _recognize(self, mask: np.ndarray) -> ClassResult:
        t0 = time.perf_counter()
        m = check_silhouette(mask)
        aligned = align_silhouette(m, self.model.size)
        P_S, P_A, P_C = self.probabilities(aligned)
        t1 = time.perf_counter()
        cs, ca, cc = (_candidates(p, self.params) for p in (P_S, P_A, P_C))
        query = QuerySilhouette(aligned >= ALIGNED_THRESHOLD)
        score = np.zeros(len(self.gallery))
        best, best_value = None, -1.0
        for s in cs:
            for a in ca:
                for c in cc:
                    template = self.model.templates[s, a, c] >= 128
                    if not template.any():
                        continue
                    likelihood = float(chamfer_likelihood(query.cost(template), self.params.chamfer_sigma))
                    value = P_S[s] * P_A[a] * P_C[c] * likelihood
                    score[s] += value
                    if value > best_value:
                        best, best_value = (int(s), int(a), int(c)), value
        t2 = time.perf_counter()
        if best is None:
            best = (int(np.argmax(score if score.any() else P_S)), int(np.argmax(P_A)), int(np.argmax(P_C)))
        fit, fits, fit_error = None, [], None
        if self.params.fit.enabled:
            if self._available_fitter() is not None:
                fit, fits, score = self._fitted_scores(query, P_S, best)
            else:
                fit_error = self._fit_error
        t3 = time.perf_counter()
        total = score.sum()
        posterior = score / total if total > 0 else P_S
        order = np.argsort(-posterior, kind="stable")
        classes = [{"class": self.gallery[i].name, "posterior": round(float(posterior[i]), 6)}
                   for i in order if posterior[i] > 0]
        shape_index = fit.class_index if fit is not None else best[0]
        motion, phase, direction = hypothesis_view(self.model, best, fit, fits, shape_index)
        azimuth, elevation = azimuth_elevation(direction)
        timings = {"forests": round((t1 - t0) * 1e3, 3), "verification": round((t2 - t1) * 1e3, 3)}
        if fit is not None:
            timings["fit"] = round((t3 - t2) * 1e3, 3)
        timings["total"] = round((t3 - t0) * 1e3, 3)
        return ClassResult(
            classes,
            dict(self.gallery[shape_index].shape),
            {"motion": motion, "phase": round(float(phase), 4)},
            {"azimuth_deg": round(float(np.degrees(azimuth)), 2),
             "elevation_deg": round(float(np.degrees(elevation)), 2)},
            best,
            timings,
            int(len(cs) * len(ca) * len(cc)),
            fit=fit,
            fits=fits,
            fit_error=fit_error,
            query=query,
            shape_probabilities=P_S,
        )

    def _fitted_scores(self, query: QuerySilhouette, P_S: np.ndarray,
                       best: tuple[int, int, int]) -> tuple[Fit, list[Fit], np.ndarray]:
        """Every class fitted from the best combination; scores P_S * exp(-OCM_fit / (2 sigma_fit^2))."""
        motion, phase = self.poses[best[1]]
        # A class the shape forest gives no weight cannot win P_S * L: it is not fitted.
        order = [k for k in np.argsort(-P_S, kind="stable") if P_S[k] > 0]
        _, fits = self.fitter().fit_all(query, best[0], motion, phase, self.model.directions[best[2]], order)
        costs = np.array([f.cost for f in fits])
        # Relative to the lowest cost: the likelihood's scale cancels in the normalisation.
        likelihood = np.exp(-(costs - costs.min()) / (2.0 * self.params.fit_sigma**2))
        score = np.zeros(len(self.gallery))
        for f, lk in zip(fits, likelihood, strict=True):
            score[f.class_index] = P_S[f.class_index] * lk
        # The winner is the ranking's first: np.argmax and the stable ranking both take the lowest
        # class index on a tie.
        top = int(np.argmax(score))
        winner = next(f for f in fits if f.class_index == top)
        return winner, fits, score
