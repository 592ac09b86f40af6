"""The shape priors the class cue can be trained with, behind one small interface.

A family gives a mesh for a shape latent x_S (a mapping of named parameters in [0, 1]) and a
pose latent x_A (a motion family and a phase in [0, 1]); `family(name)` returns it, built once
per process (the factories are module-level so that training workers can call them).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import trimesh

from ..errors import ConfigError


class HumanFamily:
    """Human bodies: MakeHuman's macro modifiers as x_S, the walk cycle and jumping jacks as x_A."""

    name = "human"
    motions = ("walk", "jumping_jack")

    def __init__(self) -> None:
        from .human import default_prior
        from .macro import MODIFIERS

        self.prior = default_prior()
        self.parameters = tuple(MODIFIERS)

    def validate(self, shape: Mapping[str, float]) -> dict[str, float]:
        """All modifiers in [0, 1] (unnamed ones at 0.5); a ConfigError on unknown names or values."""
        from .macro import validate_shape

        return validate_shape(shape)

    def pose(self, motion: str, phase: float) -> Any:
        """The pose of a pose latent (motion family, phase)."""
        from .human import pose_from_latent

        return pose_from_latent(motion, phase)

    def mesh(self, shape: Mapping[str, float], pose: Any, origin: str = "centre") -> trimesh.Trimesh:
        """The posed body."""
        return self.prior.mesh(shape, pose, origin)


class LampFamily:
    """Desk lamps (a parametric part family): link and shade proportions as x_S, nodding and
    reaching as x_A (`parts.py`)."""

    name = "lamp"
    motions = ("nod", "reach")

    def __init__(self) -> None:
        from . import parts

        self.parts = parts
        self.prior = parts.default_prior()
        self.parameters = tuple(parts.validate_shape({}))

    def validate(self, shape: Mapping[str, float]) -> dict[str, float]:
        """All proportions in [0, 1] (unnamed ones at 0.5); a ConfigError on unknown names or values."""
        return self.parts.validate_shape(shape)

    def pose(self, motion: str, phase: float) -> Any:
        """The pose of a pose latent (motion family, phase)."""
        return self.parts.pose_from_latent(motion, phase)

    def mesh(self, shape: Mapping[str, float], pose: Any, origin: str = "centre") -> trimesh.Trimesh:
        """The posed lamp."""
        return self.prior.mesh(shape, pose, origin)


_FAMILIES: dict[str, Any] = {}
FACTORIES = {"human": HumanFamily, "lamp": LampFamily}


def family(name: str) -> Any:
    """The shape prior called `name`, built once per process."""
    if name not in FACTORIES:
        raise ConfigError(f"unknown prior {name!r}; known: {', '.join(FACTORIES)}")
    if name not in _FAMILIES:
        _FAMILIES[name] = FACTORIES[name]()
    return _FAMILIES[name]


def human_family() -> HumanFamily:
    """The human prior (a picklable factory for training workers)."""
    return family("human")


def lamp_family() -> LampFamily:
    """The desk-lamp prior (a picklable factory for training workers)."""
    return family("lamp")


FACTORIES_BY_NAME = {"human": human_family, "lamp": lamp_family}  # picklable factories, for training workers
