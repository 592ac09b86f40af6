"""MakeHuman's macro modifiers and how they weight the macro targets (MakeHuman 1.x ``human.py``).

A body is ``base + sum_t w_t * target_t`` over the macro targets of ``targets/macrodetails``;
the weight of a target is the product of the *variable values* its file name lists::

    {race}-{gender}-{age}                                   (24 files)
    universal-{gender}-{age}-{muscle}-{weight}               (72)
    height/{gender}-{age}-{muscle}-{weight}-{height}         (144)
    proportions/{gender}-{age}-{muscle}-{weight}-{proportion} (108; no baby files)

with gender in {female, male}, age in {baby, child, young, old}, muscle in {minmuscle,
averagemuscle, maxmuscle}, weight in {minweight, averageweight, maxweight}, height in
{minheight, maxheight} and proportion in {uncommonproportions, idealproportions}. The values
come from the modifiers, each in [0, 1], exactly as MakeHuman's ``Human._set*Vals`` compute them:

- gender g: ``male = g``, ``female = 1 - g``.
- age a (0 = 1 year, 0.1875 = 11 years, 0.5 = 25 years, 1 = 90 years): for a < 0.5,
  ``baby = max(0, 1 - 5.333 a)``, ``young = max(0, 3.2 (a - 0.1875))``,
  ``child = max(0, min(1, 5.333 a) - young)``, ``old = 0``; for a >= 0.5, ``baby = child = 0``,
  ``old = max(0, 2 a - 1)``, ``young = 1 - old``. (5.333 and 3.2 are MakeHuman's literals.)
- muscle m: ``maxmuscle = max(0, 2 m - 1)``, ``minmuscle = max(0, 1 - 2 m)``,
  ``averagemuscle = 1 - maxmuscle - minmuscle``; weight the same with min/average/maxweight.
- height h: ``maxheight = max(0, 2 h - 1)``, ``minheight = max(0, 1 - 2 h)`` (the average
  height has no target: it is the body without a height target).
- proportions p: ``idealproportions = max(0, 2 p - 1)``, ``uncommonproportions = max(0, 1 - 2 p)``
  (the regular proportions have no target).
- race: MakeHuman's default, ``african = asian = caucasian = 1/3``; not exposed here.

The breast modifiers (cup size, firmness) stay at MakeHuman's default 0.5, whose only weighted
breast target (``averagecup-averagefirmness``) does not exist, so they add nothing and are not
loaded. At every modifier 0.5 the weighted targets are ``universal-{male,female}-young-
averagemuscle-averageweight`` (0.5 each; the male one is an empty file) and the six
``{race}-{gender}-young`` (1/6 each).

Two related definitions differ and are *not* followed: MPFB2's ``targets/macrodetails/
macro.json`` describes the same piecewise-linear parts but with ranges padded to [-0.01, 1.01]
(MPFB's own evaluation of it is not reproduced), and `anny` places its age anchors at -1/3
(newborn), 0, 1/3, 2/3, 1 and interpolates height and proportions linearly between their two
targets (so its all-0.5 body carries half of each of them, MakeHuman's none).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .latents import unit_parameters

MODIFIERS = ("gender", "age", "muscle", "weight", "height", "proportions")
DEFAULT_VALUE = 0.5
RACES = ("african", "asian", "caucasian")
GENDERS = ("female", "male")
AGES = ("baby", "child", "young", "old")
MUSCLES = ("minmuscle", "averagemuscle", "maxmuscle")
WEIGHTS = ("minweight", "averageweight", "maxweight")
HEIGHTS = ("minheight", "maxheight")
PROPORTIONS = ("uncommonproportions", "idealproportions")
VARIABLES = RACES + GENDERS + AGES + MUSCLES + WEIGHTS + HEIGHTS + PROPORTIONS


def macro_target_names() -> list[tuple[str, tuple[str, ...]]]:
    """Every macro target as (path relative to ``targets/macrodetails`` without suffix, its variables)."""
    out: list[tuple[str, tuple[str, ...]]] = []
    for race in RACES:
        for gender in GENDERS:
            for age in AGES:
                out.append((f"{race}-{gender}-{age}", (race, gender, age)))
    for gender in GENDERS:
        for age in AGES:
            for muscle in MUSCLES:
                for weight in WEIGHTS:
                    out.append((f"universal-{gender}-{age}-{muscle}-{weight}", (gender, age, muscle, weight)))
    for gender in GENDERS:
        for age in AGES:
            for muscle in MUSCLES:
                for weight in WEIGHTS:
                    for height in HEIGHTS:
                        out.append(
                            (f"height/{gender}-{age}-{muscle}-{weight}-{height}", (gender, age, muscle, weight, height))
                        )
    for gender in GENDERS:
        for age in AGES[1:]:
            for muscle in MUSCLES:
                for weight in WEIGHTS:
                    for proportion in PROPORTIONS:
                        out.append(
                            (
                                f"proportions/{gender}-{age}-{muscle}-{weight}-{proportion}",
                                (gender, age, muscle, weight, proportion),
                            )
                        )
    return out


def validate_shape(shape: Mapping[str, float] | None) -> dict[str, float]:
    """All six modifiers as floats in [0, 1] (unnamed ones at 0.5); a ConfigError on anything else."""
    return unit_parameters(shape, MODIFIERS, DEFAULT_VALUE, "a body shape", "MakeHuman macro modifier")


def variable_values(shape: Mapping[str, float] | None) -> dict[str, float]:
    """MakeHuman's variable values (``maleVal``, ``youngVal``, ...) for a shape, by variable name."""
    s = validate_shape(shape)
    g, a, m, w, h, p = (s[name] for name in MODIFIERS)
    values = {race: 1.0 / 3.0 for race in RACES}
    values.update(male=g, female=1.0 - g)
    if a < 0.5:
        young = max(0.0, (a - 0.1875) * 3.2)
        values.update(old=0.0, baby=max(0.0, 1.0 - a * 5.333), young=young, child=max(0.0, min(1.0, 5.333 * a) - young))
    else:
        old = max(0.0, a * 2.0 - 1.0)
        values.update(baby=0.0, child=0.0, old=old, young=1.0 - old)
    for low, mid, high, v in (MUSCLES + (m,), WEIGHTS + (w,)):
        values[high] = max(0.0, v * 2.0 - 1.0)
        values[low] = max(0.0, 1.0 - v * 2.0)
        values[mid] = 1.0 - (values[high] + values[low])
    values.update(maxheight=max(0.0, h * 2.0 - 1.0), minheight=max(0.0, 1.0 - h * 2.0))
    values.update(idealproportions=max(0.0, p * 2.0 - 1.0), uncommonproportions=max(0.0, 1.0 - p * 2.0))
    return values


class MacroWeights:
    """Vectorised target weights: one product over each target's variables."""

    def __init__(self, targets: list[tuple[str, tuple[str, ...]]]):
        width = max(len(variables) for _, variables in targets)
        one = len(VARIABLES)  # index of a constant 1
        self.names = [name for name, _ in targets]
        self._index = np.full((len(targets), width), one, dtype=np.int64)
        for row, (_, variables) in enumerate(targets):
            self._index[row, : len(variables)] = [VARIABLES.index(v) for v in variables]

    def __call__(self, shape: Mapping[str, float] | None) -> np.ndarray:
        """The (n_targets,) weights of a shape."""
        values = variable_values(shape)
        table = np.array([values[v] for v in VARIABLES] + [1.0])
        return np.prod(table[self._index], axis=1)
