"""Hypotheses across views: late hypotheses, fusion of poses and centres, duplicates."""


import numpy as np
import pytest
from active_helpers import (
    bunny_camera,
    observe_view,
    tracker_with,
)

from fd_active_recog.active.cue import Hypothesis
from fd_active_recog.active.hypotheses import HypothesisParams
from fd_active_recog.active.nbv import (
    alignment_rotation,
)
from fd_active_recog.errors import ConfigError


def test_a_late_hypothesis_is_scored_on_earlier_views_and_poses_fuse(active_db, active_models, camera):
    vcam = bunny_camera(active_models, camera)
    tr = tracker_with(active_db, [])
    T1, seen1, _ = observe_view(active_db, camera, vcam, np.array([0.6, 0.2, 0.7]))
    tr.add_view(T1, seen1, [])  # as if the first view's candidates had all been pruned wrongly
    assert tr.hypotheses == []
    T2, seen2, cands2 = observe_view(active_db, camera, vcam, np.array([-0.3, 0.6, 0.6]))
    tr.add_view(T2, seen2, cands2)
    best = tr.hypotheses[0]
    assert best.object == "bunny" and len(best.costs) == 2 and best.born == 1
    assert best.costs[0] < 10  # the true pose also explains the view it did not come from
    T3, seen3, cands3 = observe_view(active_db, camera, vcam, np.array([0.1, -0.7, 0.7]))
    tr.add_view(T3, seen3, cands3)
    best = tr.hypotheses[0]
    assert best.object == "bunny" and len(best.estimates) >= 2  # fused with another view's estimate
    from fd_active_recog.geometry.frames import rotation_angle_deg

    assert rotation_angle_deg(best.R_world_obj, np.eye(3)) < 10
    assert np.linalg.norm(best.centre_world) < 0.01
    costs = [h.cost for h in tr.hypotheses]
    assert costs == sorted(costs) and costs[-1] <= costs[0] + tr.params.prune_margin


def test_duplicates_are_not_added_twice(active_db, active_models, camera):
    vcam = bunny_camera(active_models, camera)
    tr = tracker_with(active_db, [])
    T, seen, cands = observe_view(active_db, camera, vcam, np.array([0.6, 0.2, 0.7]))
    tr.add_view(T, seen, cands)
    n = len(tr.hypotheses)
    tr.add_view(T, seen, cands)  # the same view again brings nothing new
    assert len(tr.hypotheses) <= n


def test_hypothesis_rotation_agrees_with_the_sphere_alignment(active_db, active_models, camera):
    vcam = bunny_camera(active_models, camera)
    d = np.array([0.6, 0.2, 0.7]) / np.linalg.norm([0.6, 0.2, 0.7])
    T, _, cands = observe_view(active_db, camera, vcam, d)
    tr = tracker_with(active_db, [])
    h = tr.from_candidates(cands[:1], T, 0)[0]
    n_model = active_db.directions[cands[0].view]
    # (12)-(15): R1 takes the candidate's model viewpoint onto the camera's scene position; the
    # hypothesis rotation (model frame -> world) does the same up to the database's view spacing.
    R1 = alignment_rotation(n_model, d, 0.0)
    np.testing.assert_allclose(R1 @ n_model, d, atol=1e-9)
    assert np.degrees(np.arccos(np.clip((h.R_world_obj @ n_model) @ d, -1, 1))) < 12


def test_two_views_triangulate_the_centre_that_one_view_leaves_loose_in_depth():
    h = Hypothesis(0, "x", np.eye(3), np.array([0.0, 0.0, 0.01]),
                   centre_estimates=[(np.array([0.0, 0.0, 0.01]), np.array([0.0, 0.0, 1.0]))])
    # The second camera looks along x: it misplaces the centre by 1 cm along its own ray only.
    h.fuse_centre(np.array([0.01, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), depth_sigma_ratio=10.0)
    np.testing.assert_allclose(h.centre_world, 0.0, atol=2e-4)
    with pytest.raises(ConfigError, match="depth_sigma_ratio"):
        HypothesisParams(depth_sigma_ratio=0.5)
