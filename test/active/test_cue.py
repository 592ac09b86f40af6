"""The cue interface: the engine adds the cues' costs per view and their energies per candidate view."""

from collections.abc import Sequence

import numpy as np

from fd_active_recog.active.cue import Cue, Hypothesis, Proposal, View
from fd_active_recog.active.engine import Engine, EpisodeParams
from fd_active_recog.active.episodes import Truth, VirtualCamera, run_episode
from fd_active_recog.active.hypotheses import HypothesisParams, HypothesisTracker
from fd_active_recog.active.nbv import Reachability
from fd_active_recog.geometry.frames import make_transform
from fd_active_recog.silhouette.cue import SilhouetteCue


class ObjectPrior(Cue):
    """A cue that proposes nothing and costs every hypothesis of some objects a fixed amount on
    each view: a stand-in for evidence the silhouette cannot see (a depth bulge, a colour)."""

    name = "object_prior"

    def __init__(self, cost_by_object: dict[int, float], separation: float = 0.0) -> None:
        self.cost_by_object = cost_by_object
        self.separation = separation

    def propose(self, view: View) -> Proposal:
        return Proposal([], evidence=view.T_world_cam)

    def score(self, hypotheses: Sequence[Hypothesis], evidence) -> np.ndarray:
        return np.array([self.cost_by_object.get(h.object_index, 0.0) for h in hypotheses])

    def pair_energy(self, hypotheses: Sequence[Hypothesis], directions_world: np.ndarray) -> np.ndarray:
        n = len(hypotheses)
        return np.full((n, n, len(directions_world)), self.separation) * (1 - np.eye(n))[:, :, None]


def episode(db, models, camera, cues, name="sphere", seed=3):
    engine = Engine(db, cues, EpisodeParams(min_views=1), seed=seed, models=models)
    rng = np.random.default_rng(seed)
    truth = Truth(next(m for m in models if m.name == name), make_transform(np.eye(3), np.zeros(3)))
    vcam = VirtualCamera(truth, camera, Reachability(), rng, directions=engine.sphere.directions)
    return run_episode(engine, vcam, np.array([0.3, 0.2, 0.9]) / np.linalg.norm([0.3, 0.2, 0.9]), rng)


def test_a_second_cue_s_costs_add_to_the_silhouette_s(active_db, active_models, camera):
    names = active_db.object_names
    # A sphere and a bigger sphere further away cast the same silhouette: the silhouette cue
    # alone cannot say which; a cue that costs the big sphere 30 a view settles it.
    alone = episode(active_db, active_models, camera, [SilhouetteCue(active_db)])
    prior = ObjectPrior({names.index("big_sphere"): 30.0})
    fused = episode(active_db, active_models, camera, [SilhouetteCue(active_db), prior])
    assert fused.result.object == "sphere"
    both = {c["object"] for c in alone.result.steps[0].classes}
    assert {"sphere", "big_sphere"} <= both  # the silhouette left both open on the first view
    against = ObjectPrior({names.index("sphere"): 30.0})
    assert episode(active_db, active_models, camera, [SilhouetteCue(active_db), against]).result.object == "big_sphere"


def test_the_tracker_sums_capped_costs_and_energies_over_the_cues(active_db):
    names = active_db.object_names
    hyps = [Hypothesis(names.index("sphere"), "sphere", np.eye(3), np.zeros(3)),
            Hypothesis(names.index("cylinder"), "cylinder", np.eye(3), np.zeros(3))]
    a = ObjectPrior({names.index("cylinder"): 1e9}, separation=0.5)
    b = ObjectPrior({names.index("cylinder"): 2.0, names.index("sphere"): 1.0}, separation=0.25)
    tr = HypothesisTracker(active_db, [a, b], HypothesisParams(max_view_cost=50.0))
    np.testing.assert_allclose(tr.view_cost(hyps, [np.eye(4), np.eye(4)]), [1.0, 52.0])  # 1e9 capped at 50
    np.testing.assert_allclose(tr.view_cost(hyps, [None, np.eye(4)]), [1.0, 2.0])  # a cue that saw nothing adds 0
    E = tr.pair_energy(hyps, np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(E[0, 1], [0.75, 0.75])
    np.testing.assert_allclose(E[0, 0], [0.0, 0.0])
