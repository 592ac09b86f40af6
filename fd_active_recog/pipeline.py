"""The engine as the package's faces build it: the active parameter file and the cues of a database.

The engine (active/) knows cues only through their interface; this is the one place that
chooses them. A silhouette database gives the silhouette cue.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .active.engine import Engine, EpisodeParams
from .active.hypotheses import HypothesisParams
from .active.nbv import PlannerKind, PlannerParams, Reachability
from .config import params_from_mapping, read_param_block
from .errors import ConfigError
from .objects.models import ObjectModel
from .silhouette.cue import SilhouetteCue
from .silhouette.database import Database
from .silhouette.recognizer import RecognizerParams
from .silhouette.refine import RefineParams

# Wider single-view candidate sets than for one-shot recognition: the views decide.
ACTIVE_RECOGNIZER = {"fine_ratio": 6.0, "fine_floor": 0.02, "max_candidates": 20}


@dataclass(frozen=True)
class ActiveParams(EpisodeParams):
    """An active parameter file (config/active.yaml): the episode's rules and the silhouette cue's settings."""

    recognizer: RecognizerParams = field(default_factory=lambda: RecognizerParams(**ACTIVE_RECOGNIZER))
    final_refine: bool = True  # refine the result's pose on the seen silhouettes (needs the meshes)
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
            reachability=Reachability.from_dict, refine=block(RefineParams, "refine"))

    @classmethod
    def from_file(cls, path: str | Path | None) -> ActiveParams:
        """From a YAML file such as config/active.yaml (its `active:` block); the defaults for None."""
        return cls.from_dict(read_param_block(path, "active")) if path else cls()


def make_engine(db: Database, params: ActiveParams = ActiveParams(), planner: str = PlannerKind.NBV, seed: int = 0,
                models: list[ObjectModel | None] | None = None) -> Engine:
    """An engine over `db` with the cues it supports; `models` (database order) for the final refinement."""
    cue = SilhouetteCue(db, params.recognizer, params.hypotheses, params.refine if params.final_refine else None)
    return Engine(db, [cue], params, planner, seed, models)
