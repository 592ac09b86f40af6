"""Active class recognition: when one view leaves the class open, a second view planned over
class hypotheses instead of object hypotheses, and the two views fused.

After the first view, each of the leading classes is hypothesised at its own fitted pose and
camera (`ClassResult.fits`; without the fit, at the best template combination). A candidate
second view is the first camera turned about the vertical axis by an azimuth offset the arm can
make; each hypothesis predicts its silhouette there (the prior's mesh at that pose, rendered from
the turned camera and aligned). The offset taken is the one after which the true class is
expected to be the likeliest (`expected_correct`), with the recognizer's own likelihood width.
The two views' posteriors multiply (the views are taken as independent given the class).

Measured (docs/benchmarks.md): after one view at 72-87 %, any turn but the half turn helps, and the
planned turn was no better than a random one on the validation scenes (88.3 % against 88.2 %)
and on one benchmark seed's (81.7 % both), 5.5 points better on the other's. The engine's class
cue (`cue.py`) plans over any reachable view instead.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import ConfigError
from .fitting import MeshSilhouettes, QuerySilhouette
from .recognizer import ClassResult, hypothesis_view
from .training import RENDER, RENDER_DISTANCE_RADII, ClassModel

OFFSETS_DEG = tuple(range(30, 360, 30))  # azimuth turns the planner chooses from


def turned(direction: np.ndarray, offset_deg: float) -> np.ndarray:
    """A camera direction turned about the vertical (z) axis by `offset_deg`."""
    a = np.radians(offset_deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1], direction[2]])


def expected_correct(prior: np.ndarray, cost: np.ndarray, sigma: float) -> float:
    """sum_h pi_h P(h | S_h): the expected fused posterior of the true class when hypothesis h's predicted
    silhouette is seen, with likelihoods exp(-OCM(S_h, S_g) / (2 sigma^2)) (cost: symmetric, zero diagonal)."""
    pi = np.asarray(prior, dtype=np.float64)
    L = np.exp(-np.asarray(cost, dtype=np.float64) / (2.0 * sigma**2))
    # (L pi)_h >= pi_h L_hh = pi_h > 0 wherever pi_h > 0; a hypothesis of no weight adds nothing.
    live = pi > 0
    return float((pi[live] ** 2 * np.diag(L)[live] / (L @ pi)[live]).sum())


def plan_second_view(model: ClassModel, prior, result: ClassResult, leading: int = 4,
                     offsets: Sequence[float] = OFFSETS_DEG, sigma: float = 0.03, rule: str = "expected",
                     silhouettes: MeshSilhouettes | None = None) -> float:
    """The azimuth offset after which the true class is expected to be the likeliest.

    Each leading hypothesis h (posterior pi_h, at its own fitted pose and camera when the result
    has them) predicts its silhouette S_h(t) from the camera turned by t. Were h true, the second
    view's likelihood of g is exp(-OCM(S_h(t), S_g(t)) / (2 sigma^2)) (sigma: the recognizer's default
    fit_sigma; pass another recognizer's), so
    the fused posterior of h is pi_h L_hh / sum_g pi_g L_hg; the offset maximising its expectation
    sum_h pi_h P(h | h, t) is taken (ties: the smallest turn). rule="separation" is the earlier
    energy: the posterior-weighted sum of pairwise costs, which large differences between unlikely
    hypotheses dominate.
    """
    if rule not in ("expected", "separation"):
        raise ConfigError(f"second-view rule must be 'expected' or 'separation', not {rule!r}")
    names = [c.name for c in model.classes]
    hyps = [(names.index(c["class"]), c["posterior"]) for c in result.classes[:leading]]
    if len(hyps) < 2 or result.best is None:
        return float(offsets[0])
    # (class, motion, phase, first direction) of each hypothesis
    views = [(k, *hypothesis_view(model, result.best, result.fit, result.fits, k)) for k, _ in hyps]
    sil = silhouettes or MeshSilhouettes(prior, model.size, RENDER, RENDER_DISTANCE_RADII)
    pi = np.array([w for _, w in hyps], dtype=np.float64)
    pi = pi / pi.sum()
    best, best_value = float(offsets[0]), -np.inf
    try:
        meshes = [sil.posed(model.classes[k].shape, motion, phase) for k, motion, phase, _ in views]

        def costs(off: float) -> np.ndarray:
            predicted = [sil.aligned(m, turned(d, off)) for m, (_, _, _, d) in zip(meshes, views, strict=True)]
            n = len(predicted)
            cost = np.zeros((n, n))
            for i in range(n):
                q = QuerySilhouette(predicted[i]) if predicted[i].any() else None
                for j in range(i + 1, n):
                    cost[i, j] = cost[j, i] = q.cost(predicted[j]) if q is not None else 1.0
            return cost

        for off in offsets:
            cost = costs(off)
            value = (float((np.outer(pi, pi) * np.triu(cost, 1)).sum()) if rule == "separation"
                     else expected_correct(pi, cost, sigma))
            if value > best_value + 1e-12:
                best, best_value = float(off), value
    finally:
        if silhouettes is None:
            sil.clear()
    return best


def fuse(results: Sequence[ClassResult], names: Sequence[str]) -> list[dict]:
    """The product of the views' class posteriors, renormalised, ranked."""
    p = np.ones(len(names))
    for r in results:
        q = np.full(len(names), 1e-6)  # a class a view did not rank keeps a little mass
        for c in r.classes:
            q[names.index(c["class"])] = max(c["posterior"], 1e-6)
        p *= q / q.sum()
    p /= p.sum()
    order = np.argsort(-p, kind="stable")
    return [{"class": names[i], "posterior": round(float(p[i]), 6)} for i in order]
