"""Helpers of the active-recognition tests: small episodes, trackers and views."""

from pathlib import Path

import numpy as np

from fd_active_recog.active.cue import View
from fd_active_recog.active.episodes import Truth, VirtualCamera, run_episode
from fd_active_recog.active.hypotheses import HypothesisTracker
from fd_active_recog.active.nbv import (
    Reachability,
    camera_pose,
)
from fd_active_recog.geometry.frames import make_transform, rotation_between
from fd_active_recog.objects.models import model_from_entry
from fd_active_recog.pipeline import ActiveParams, make_engine
from fd_active_recog.silhouette.cue import SilhouetteCue


def prim(name, **p):
    return model_from_entry({"name": name, "primitive": p}, Path("."))


def model(models, name):
    return next(m for m in models if m.name == name)


def tracker_with(active_db, hyps):
    tr = HypothesisTracker(active_db, [SilhouetteCue(active_db)])
    tr.hypotheses = hyps
    return tr


def tracker_with_none():
    class Empty:
        hypotheses = []

        def classes(self, directions):
            return []

    return Empty()


def run(active_db, active_models, camera, name, start, R_world_obj=None, **overrides):
    params = ActiveParams(**overrides)
    engine = make_engine(active_db, params)
    rng = np.random.default_rng(5)
    truth = Truth(model(active_models, name), make_transform(np.eye(3) if R_world_obj is None else R_world_obj,
                                                             np.zeros(3)))
    vcam = VirtualCamera(truth, camera, params.reachability, rng, directions=engine.sphere.directions)
    return engine, run_episode(engine, vcam, start / np.linalg.norm(start), rng)


def end_on(direction):
    """Orientation that points the cylinder's axis (model z) along `direction`."""
    return rotation_between(np.array([0, 0, 1.0]), direction / np.linalg.norm(direction))


def bunny_camera(active_models, camera):
    """A virtual camera around the bunny in the identity pose, every direction reachable."""
    return VirtualCamera(Truth(model(active_models, "bunny"), np.eye(4)), camera,
                         Reachability(elevation_min_deg=-90), np.random.default_rng(2))


def observe_view(active_db, camera, vcam, direction):
    """(camera pose, the silhouette cue's evidence as one view's evidence list, its candidates)."""
    image, T = vcam.capture(camera_pose(np.zeros(3), direction / np.linalg.norm(direction), 0.45))
    proposal = SilhouetteCue(active_db).propose(View(image, camera, T))
    return T, [proposal.evidence], proposal.candidates
