"""The engine as the package's faces build it: the active parameter file and the cues of a database.

The engine (active/) knows cues only through their interface; this is the one place that
chooses them. A silhouette database gives the silhouette cue; one built with depth, the depth
cue too.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np

from .active.cue import Cue, Hypothesis, SegmentationCheck, View
from .active.engine import Engine, EpisodeParams
from .active.hypotheses import HypothesisParams
from .active.nbv import PlannerKind, PlannerParams, Reachability
from .config import params_from_mapping, read_param_block
from .depth.cue import DepthCue
from .depth.icp import IcpParams
from .errors import ConfigError
from .geometry.frames import centred_from_own, make_transform, own_from_centred
from .objects.models import ObjectModel
from .silhouette.cue import SilhouetteCue
from .silhouette.database import Database
from .silhouette.recognizer import RecognizerParams, SingleViewRecognizer
from .silhouette.refine import RefineParams

# Wider single-view candidate sets than for one-shot recognition: the views decide.
ACTIVE_RECOGNIZER = {"fine_ratio": 6.0, "fine_floor": 0.02, "max_candidates": 20}


@dataclass(frozen=True)
class ActiveParams(EpisodeParams):
    """An active parameter file (config/active.yaml): the episode's rules and the silhouette cue's settings."""

    recognizer: RecognizerParams = field(default_factory=lambda: RecognizerParams(**ACTIVE_RECOGNIZER))
    final_refine: bool = True  # refine the result's pose on the seen views (needs the meshes)
    use_silhouette: bool = True
    use_depth: bool = True  # when the database holds depth signatures and the views come with depth
    icp: bool = True  # refine the result's pose by point-to-plane ICP on the depth views (with final_refine)
    refine: RefineParams = field(default_factory=RefineParams)

    @classmethod
    def from_dict(cls, doc: dict | None) -> ActiveParams:
        """From a mapping such as config/active.yaml."""
        def block(kind: type, name: str):
            return lambda d: params_from_mapping(kind, d, f"active.{name}")

        def recognizer(d):
            if d is not None and not isinstance(d, dict):
                raise ConfigError(f"active.recognizer must be a mapping, got {type(d).__name__}")
            return RecognizerParams.from_dict({**ACTIVE_RECOGNIZER, **(d or {})})

        return params_from_mapping(
            cls, doc, "active", planner=block(PlannerParams, "planner"),
            hypotheses=block(HypothesisParams, "hypotheses"), recognizer=recognizer,
            reachability=Reachability.from_dict, refine=block(RefineParams, "refine"),
            segmentation_check=block(SegmentationCheck, "segmentation_check"))

    @classmethod
    def from_file(cls, path: str | Path | None) -> ActiveParams:
        """From a YAML file such as config/active.yaml (its `active:` block); the defaults for None."""
        return cls.from_dict(read_param_block(path, "active")) if path else cls()


def make_engine(db: Database, params: ActiveParams = ActiveParams(), planner: str = PlannerKind.NBV, seed: int = 0,
                models: list[ObjectModel | None] | None = None) -> Engine:
    """An engine over `db` with the cues it supports; `models` (database order) for the final refinement."""
    return Engine(db, make_cues(db, params, models), params, planner, seed, models)


def make_cues(db: Database, params: ActiveParams = ActiveParams(),
              models: list[ObjectModel | None] | None = None) -> list[Cue]:
    """The cues that are on and that the database supports, silhouette first (its segmentation
    serves the depth cue)."""
    cues: list[Cue] = []
    if params.use_silhouette:
        cues.append(SilhouetteCue(db, params.recognizer, params.hypotheses,
                                  params.refine if params.final_refine else None))
    if params.use_depth and db.depth is not None:
        cues.append(DepthCue(db, models, IcpParams() if params.final_refine and params.icp else None,
                             energy_unit=params.hypotheses.sigma_f))
    if not cues:
        raise ConfigError("no cue is on: set use_silhouette, or use_depth with a database built with --depth")
    return cues


class CueMode(StrEnum):
    """Which cues rank a single view (`recognize --cue`)."""

    SILHOUETTE = "silhouette"
    DEPTH = "depth"
    FUSED = "fused"


class SingleViewFusion:
    """One view ranked by the cues that are on (`recognize --cue`).

    `fused`: the silhouette's candidates, each costing its silhouette misfit plus its depth cost
    (the distance (6) to the database view its pose predicts, in the depth cue's sigmas). The
    silhouette misfit is what the silhouette recognition ranked by: the overlap of the fitted
    mesh, (1 - IoU) / VERIFIED_IOU_SIGMA, where it verified the view, else the fine residual in
    units of sigma_f. `depth`: the candidates of both cues ranked by the depth cost alone.
    Either way the best pose is then refined by point-to-plane ICP on the view's cloud.
    """

    VERIFIED_IOU_SIGMA = 0.01  # one point of overlap costs as much as one sigma of depth misfit

    def __init__(self, db: Database, mode: CueMode | str, recognizer: SingleViewRecognizer,
                 models: list[ObjectModel | None] | None = None,
                 costs: HypothesisParams = HypothesisParams()) -> None:
        self.mode = CueMode(mode)
        if self.mode is not CueMode.SILHOUETTE and db.depth is None:
            raise ConfigError(f"--cue {self.mode} needs a database built with 'build-db --depth'")
        self.db = db
        self.recognizer = recognizer
        self.costs = costs
        self.depth = DepthCue(db, models, energy_unit=costs.sigma_f) if db.depth is not None else None

    def _hypothesis(self, c) -> Hypothesis:
        T = centred_from_own(np.asarray(c.T_cam_obj, float), self.db.centres[c.object_index])
        return Hypothesis(c.object_index, c.object, T[:3, :3], T[:3, 3])

    def _silhouette_cost(self, c, verified: bool) -> float:
        if verified and getattr(c, "iou", None) is not None:
            return (1.0 - float(c.iou)) / self.VERIFIED_IOU_SIGMA
        return float(c.cost) / self.costs.sigma_f

    def recognize(self, image: np.ndarray, camera, distance: float | None, depth: np.ndarray | None) -> dict:
        """The JSON line of one image: silhouette recognition's keys, ranked by the chosen cues,
        plus `cue`, each candidate's per-cue `costs`, and the depth view's summary."""
        single = self.recognizer.recognize(image, camera, distance)
        out = {**single.to_json(), "cue": self.mode.value}
        if self.mode is CueMode.SILHOUETTE or self.depth is None:
            return out
        t0 = time.perf_counter()
        view = View(image, camera, np.eye(4), distance, depth,
                    None if single.contour is None else single.contour.region)
        # Fused, the silhouette's candidates carry the poses: depth only scores them.
        depth_prop = self.depth.propose(view, with_candidates=self.mode is CueMode.DEPTH)
        out["flags"] = {**out["flags"], **{k: v for k, v in depth_prop.flags.items() if isinstance(v, bool)}}
        ev = depth_prop.evidence
        out["depth"] = {"error": depth_prop.flags.get("depth_error")} if ev is None else {
            "error": None, "points": len(ev.cloud), "leaf_mm": round(ev.cloud.leaf * 1e3, 3),
            "signatures": len(ev.signatures)}
        if ev is None:  # no usable depth: the silhouette's answer stands
            out["timings_ms"] = {**out["timings_ms"], "depth": round((time.perf_counter() - t0) * 1e3, 4)}
            return out
        sources = list(single.candidates)
        if self.mode is CueMode.DEPTH:
            sources += list(depth_prop.candidates)
        hyps = [self._hypothesis(c) for c in sources]
        depth_cost = self.depth.score(hyps, ev) if hyps else np.zeros(0)
        if self.mode is CueMode.FUSED:
            sil_cost = np.array([self._silhouette_cost(c, single.verified) for c in sources])
            total = sil_cost + np.minimum(depth_cost, self.costs.max_view_cost)
        else:
            total = depth_cost
        order = np.argsort(total, kind="stable")
        candidates = []
        for i in order:
            T = hyps[i].T_world_obj(self.db.centres[hyps[i].object_index])
            costs = {"depth": _finite(depth_cost[i])}
            if self.mode is CueMode.FUSED:
                costs = {"silhouette": _finite(sil_cost[i]), **costs}
            candidates.append({"object": hyps[i].object, "cost": _finite(total[i]), "costs": costs,
                               "distance": float(np.linalg.norm(T[:3, 3])), "pose": {"matrix": T.tolist()}})
        if candidates:
            best = hyps[order[0]]
            model = self.depth.models[best.object_index]
            if model is not None and self.depth.icp is not None:
                fit = self.depth.refine(model, make_transform(best.R_world_obj, best.centre_world), [ev])
                if fit is not None:
                    T_ref = own_from_centred(fit[0], self.db.centres[best.object_index])
                    candidates[0]["pose_before_icp"] = candidates[0]["pose"]
                    candidates[0]["pose"] = {"matrix": T_ref.tolist()}
                    out["icp"] = {"rms_before_mm": round(fit[1] * 1e3, 4), "rms_after_mm": round(fit[2] * 1e3, 4)}
        out["candidates"] = candidates
        out["objects"] = list(dict.fromkeys(c["object"] for c in candidates))
        out["costs"] = candidates[0]["costs"] if candidates else None
        out["timings_ms"] = {**out["timings_ms"], "depth": round((time.perf_counter() - t0) * 1e3, 4)}
        return out


def _finite(x: float) -> float | None:
    return round(float(x), 6) if np.isfinite(x) else None
