"""Active class recognition: when one view leaves the class open, a second view planned with the
energy idea of method A, over class hypotheses instead of object hypotheses.

After the first view, each of the leading classes is hypothesised at the first view's fitted pose
and camera (or its best template combination without the fit). A candidate second view is the
first camera turned about the vertical axis by an azimuth offset the arm can make; each
hypothesis predicts its silhouette there (the prior's mesh at that pose, rendered from the
turned camera and aligned), and the offset whose predictions are the most different (the
posterior-weighted symmetric oriented chamfer cost between every pair of hypotheses) is taken.
The two views' posteriors multiply (the views are independent given the class).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .chamfer import mask_chamfer
from .recognizer import ClassResult
from .training import ClassModel, render_aligned

OFFSETS_DEG = tuple(range(30, 360, 30))  # azimuth turns the planner chooses from


def turned(direction: np.ndarray, offset_deg: float) -> np.ndarray:
    """A camera direction turned about the vertical (z) axis by `offset_deg`."""
    a = np.radians(offset_deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1], direction[2]])


def plan_second_view(model: ClassModel, prior, result: ClassResult, leading: int = 3,
                     offsets: Sequence[float] = OFFSETS_DEG) -> float:
    """The azimuth offset whose predicted silhouettes tell the leading class hypotheses apart best."""
    names = [c.name for c in model.classes]
    hyps = [(names.index(c["class"]), c["posterior"]) for c in result.classes[:leading]]
    if len(hyps) < 2 or result.best is None:
        return float(offsets[0])
    if result.fit is not None:
        motion, phase, d0 = result.fit.motion, result.fit.phase, result.fit.direction
    else:
        _, pose, cam = result.best
        motion, phase = model.poses[pose]
        d0 = model.directions[cam]
    meshes = [prior.mesh(model.classes[s].shape, prior.pose(motion, phase)) for s, _ in hyps]
    best, best_energy = float(offsets[0]), -1.0
    for off in offsets:
        d = turned(d0, off)[None]
        sil = [render_aligned(np.asarray(m.vertices), np.asarray(m.faces), d, model.size)[0] >= 128 for m in meshes]
        energy = 0.0
        for i in range(len(hyps)):
            for j in range(i + 1, len(hyps)):
                if sil[i].any() and sil[j].any():
                    energy += hyps[i][1] * hyps[j][1] * mask_chamfer(sil[i], sil[j])
        if energy > best_energy:
            best, best_energy = float(off), energy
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
