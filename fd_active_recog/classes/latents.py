"""Checks shared by the shape priors' latents: named parameters and phases in [0, 1]."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from numbers import Real
from typing import Any, ClassVar

import numpy as np

from ..errors import ConfigError


def unit_value(value: Any, what: str) -> float:
    """`value` as a float in [0, 1]; a ConfigError naming `what` otherwise."""
    if isinstance(value, bool) or not isinstance(value, Real | np.floating | np.integer):
        raise ConfigError(f"{what} must be a number in [0, 1], not {value!r}")
    value = float(value)
    if not math.isfinite(value) or not 0.0 <= value <= 1.0:
        raise ConfigError(f"{what} must lie in [0, 1], got {value}")
    return value


def unit_parameters(shape: Mapping[str, float] | None, names: Sequence[str], default: float,
                    kind: str, noun: str) -> dict[str, float]:
    """Every one of `names` as a float in [0, 1] (unnamed ones at `default`); a ConfigError on an
    unknown name or a bad value (`kind`: "a body shape", `noun`: "macro modifier")."""
    shape = {} if shape is None else shape
    if not isinstance(shape, Mapping):
        raise ConfigError(f"{kind} is a mapping of {noun} names to values, not {type(shape).__name__}")
    unknown = sorted(str(k) for k in shape if k not in names)
    if unknown:
        raise ConfigError(f"unknown {noun}(s) {', '.join(unknown)}; known: {', '.join(names)}")
    return {name: unit_value(shape.get(name, default), f"{noun} {name}") for name in names}


@dataclass(frozen=True)
class MotionPhase:
    """A point of a periodic motion (a pose latent x_A): `phase` in [0, 1], 0 and 1 the same pose."""

    phase: float = 0.0
    motion: ClassVar[str] = "motion"

    def __post_init__(self) -> None:
        unit_value(self.phase, f"{self.motion} phase")
