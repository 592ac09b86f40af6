"""The cue interface of the engine: what a cue proposes for a view, how it scores hypotheses on a
view, what energy it gives a candidate view for each pair of hypotheses, how it refines a pose.

A cue is one way of looking at a view (silhouettes; later depth and class shapes). The engine
and the planner know cues only through this interface, and the costs of the cues that are on
add up per view, as their energies do per candidate view. The pattern is that of a plugin map
(rosbags' storage plugins): the interface here, the implementations beside their own maths.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..errors import ConfigError
from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import chordal_mean, make_transform, own_from_centred
from ..geometry.viewsphere import ViewSphere
from ..objects.models import ObjectModel


class Catalogue(Protocol):
    """The known objects as the engine needs them (a database provides this)."""

    @property
    def object_names(self) -> list[str]:
        """Object names in index order."""

    centres: np.ndarray  # (objects, 3) model centre in each object's own frame
    sphere: ViewSphere  # the viewpoints every cue's database was made from: the planner's candidates


@dataclass
class View:
    """One camera view: the image, the intrinsics, where the camera was, and what else is known."""

    image: np.ndarray
    camera: CameraIntrinsics
    T_world_cam: np.ndarray
    distance: float | None = None  # camera to object centre, metres, when the arm knows it (the size cue)
    depth: np.ndarray | None = None  # (H, W) float metres registered to the image, NaN or 0 for no return
    mask: np.ndarray | None = None  # the object's pixels as the first cue that found them saw them


class PoseCandidate(Protocol):
    """An object and the pose of its own frame in the camera that a cue proposes for a view."""

    object_index: int
    object: str
    T_cam_obj: np.ndarray


@dataclass
class Proposal:
    """What a cue made of one view: its candidates, best first, and its evidence for scoring."""

    candidates: Sequence[PoseCandidate]
    evidence: Any | None  # the cue's record of the view for `score`; None when the view gave it nothing
    flags: dict[str, bool] = field(default_factory=dict)
    mask: np.ndarray | None = None  # the object's pixels as this cue found them (pictures, other cues)

    @property
    def objects(self) -> list[str]:
        """Distinct objects among the candidates, best first."""
        return list(dict.fromkeys(c.object for c in self.candidates))


@dataclass
class Hypothesis:
    """An object and the pose of its centred model frame in the world, with its evidence."""

    object_index: int
    object: str
    R_world_obj: np.ndarray
    centre_world: np.ndarray
    costs: list[float] = field(default_factory=list)  # one per view seen so far, all cues summed
    born: int = 0
    members: int = 1  # equivalent hypotheses merged into this one
    estimates: list[np.ndarray] = field(default_factory=list)  # per-view rotation estimates
    # Per-view (centre, unit viewing ray): a view fixes the centre across its ray far better than
    # along it, where only the silhouette's scale speaks.
    centre_estimates: list[tuple[np.ndarray, np.ndarray | None]] = field(default_factory=list)
    # What else a cue's candidate fixed besides the rigid pose (the class cue: the body's pose
    # latent, motion and phase); the cue that made it reads it, the tracker carries it.
    latent: dict | None = None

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
            **({"latent": self.latent} if self.latent is not None else {}),
        }


class Cue(ABC):
    """One cue of the engine. Costs are negative log likelihoods up to a constant, in units the
    cues share (a cost of 1 is one sigma of misfit), so that they add up."""

    name: str = ""

    @abstractmethod
    def propose(self, view: View) -> Proposal:
        """Candidates (object + pose) for one view, and the evidence that `score` reads later."""

    @abstractmethod
    def score(self, hypotheses: Sequence[Hypothesis], evidence: Any) -> np.ndarray:
        """Cost of one view for each hypothesis, shape (H,); inf where a hypothesis cannot explain it."""

    def estimate(self, hypotheses: Sequence[Hypothesis], evidence: Any) -> list[tuple[np.ndarray, np.ndarray]] | None:
        """Each hypothesis' own (R_world_obj, centre_world) from one view, for pose fusion; None when
        the cue gives no pose of its own."""
        return None

    @abstractmethod
    def pair_energy(self, hypotheses: Sequence[Hypothesis], directions_world: np.ndarray) -> np.ndarray:
        """How well a camera at each world direction would tell each pair apart: (H, H, V), >= 0."""

    def refine(self, model: ObjectModel, T_world_centred: np.ndarray,
               evidence: Sequence[Any]) -> tuple[np.ndarray, float, float] | None:
        """(refined T_world_centred, fit before, fit after) on every view's evidence; None when the
        cue does not refine poses."""
        return None

    def agreement(self, hypotheses: Sequence[Hypothesis], evidence: Any, models: Sequence[ObjectModel | None],
                  params: SegmentationCheck) -> float | None:
        """How well the object's region in this view agrees with what the leading hypotheses
        predict there (1: exactly, 0: not at all); None when the cue cannot tell."""
        return None


@dataclass(frozen=True)
class SegmentationCheck:
    """When a view's object region is taken as evidence: it must agree with the silhouette some
    leading hypothesis predicts from the camera pose (see SilhouetteCue.agreement)."""

    enabled: bool = True
    hypotheses: int = 8  # the leading hypotheses whose predictions count
    # Overlap with a prediction moved onto the region's centroid and area: one view leaves the
    # depth, so the prediction's size and place, loose, while a patch of background or an object
    # joined to the table edge has another shape.
    min_overlap: float = 0.5
    # The region's centroid may lie this many of the prediction's equivalent radii from the
    # prediction's centroid, and its area differ by this factor either way.
    max_offset: float = 2.0
    max_area_ratio: float = 4.0

    def __post_init__(self) -> None:
        if self.hypotheses < 1:
            raise ConfigError(f"segmentation_check.hypotheses must be >= 1, got {self.hypotheses}")
        if not 0 <= self.min_overlap < 1:
            raise ConfigError(f"segmentation_check.min_overlap must be in [0, 1), got {self.min_overlap}")
        if self.max_offset <= 0 or self.max_area_ratio < 1:
            raise ConfigError("segmentation_check: max_offset must be > 0 and max_area_ratio >= 1")
