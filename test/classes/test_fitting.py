"""Method C's verification at fitted poses: the compass search, the moved meshes and the compiled kernels."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mask_shapes import blobs

from fd_active_recog.classes.chamfer import (
    mask_chamfer,
)
from fd_active_recog.classes.fitting import (
    ClassFitter,
    FitParams,
    MeshSilhouettes,
    QuerySilhouette,
    azimuth_elevation,
    compass_search,
    direction_of,
)
from fd_active_recog.classes.priors import lamp_family
from fd_active_recog.classes.training import RENDER, RENDER_DISTANCE_RADII, render_aligned
from fd_active_recog.errors import ConfigError

LAMPS = [{"lower_arm": 0.0, "upper_arm": 0.0, "base_radius": 1.0},
         {"lower_arm": 1.0, "upper_arm": 1.0, "base_radius": 0.0, "head_radius": 0.0},
         {"head_radius": 1.0, "head_depth": 1.0}]


@pytest.mark.parametrize("seed", range(4))
def test_the_query_cost_is_the_symmetric_chamfer(seed):
    a, b = blobs(seed), blobs(seed + 100)
    # mask_chamfer's value, except where two edge points tie for nearest with different orientations
    assert QuerySilhouette(a).cost(b) == pytest.approx(mask_chamfer(a, b), abs=0.01)
    assert QuerySilhouette(a).cost(a) == pytest.approx(0.0, abs=1e-6)  # float32 transforms
    assert QuerySilhouette(a).cost(np.zeros_like(a)) == 1.0


def test_mesh_silhouettes_are_the_training_renders_and_are_posed_once():
    fam = lamp_family()
    shape = fam.validate(LAMPS[0])
    sil = MeshSilhouettes(fam, 64, RENDER, RENDER_DISTANCE_RADII)
    first = sil.posed(shape, "nod", 0.1)
    later = sil.posed(shape, "reach", 1.6)  # phases wrap: the motions are cycles
    assert sil.posed(shape, "reach", 0.6) is later and first is not later
    vertices = fam.prior.vertices(shape, fam.pose("reach", 0.6), origin="centre")
    d = direction_of(0.7, 0.25)
    assert np.array_equal(sil.aligned(later, d), render_aligned(vertices, fam.prior.faces, d[None], 64)[0] >= 128)
    sil.clear()
    assert sil.posed(shape, "reach", 0.6) is not later


def test_compass_search_finds_a_minimum_and_keeps_frozen_axes():
    target = np.array([0.3, -1.2, 2.0])
    calls = []

    def cost(x):
        calls.append(x.copy())
        return float(((x - target) ** 2 * [1.0, 4.0, 0.5]).sum())

    x, c, n = compass_search(cost, [0.0, 0.0, 0.0], [0.5, 0.5, 0.5], 1 / 64)
    assert np.abs(x - target).max() < 0.5 / 64 and c == pytest.approx(cost(x)) and n == len(calls) - 1
    again = compass_search(cost, [0.0, 0.0, 0.0], [0.5, 0.5, 0.5], 1 / 64)
    assert np.array_equal(again[0], x)  # deterministic
    frozen, _, _ = compass_search(cost, [0.0, 0.0, 0.0], [0.5, 0.5, 0.5], 1 / 64, axes=(1, 2))
    assert frozen[0] == 0.0 and abs(frozen[1] - target[1]) < 0.01


def test_directions_and_angles_round_trip():
    for az, el in ((0.3, 0.2), (-2.5, -0.4), (3.0, 1.2)):
        d = direction_of(az, el)
        assert np.linalg.norm(d) == pytest.approx(1.0)
        assert azimuth_elevation(d) == pytest.approx((az, el))


def test_the_fit_recovers_an_off_grid_pose_and_ranks_the_true_class_first():
    fam = lamp_family()
    shapes = [fam.validate(s) for s in LAMPS]
    truth = dict(phase=0.37, azimuth=1.0, elevation=0.3)
    vertices = fam.prior.vertices(shapes[1], fam.pose("nod", truth["phase"]), origin="centre")
    query = QuerySilhouette(render_aligned(vertices, fam.prior.faces,
                                           direction_of(truth["azimuth"], truth["elevation"])[None], 64)[0] >= 128)
    fitter = ClassFitter(MeshSilhouettes(fam, 64, RENDER, RENDER_DISTANCE_RADII), shapes, poses_per_motion=6,
                         cameras=12)
    start = dict(phase=truth["phase"] + 0.05, azimuth=truth["azimuth"] + 0.15, elevation=truth["elevation"] - 0.12)
    start_cost = fitter.fit_one(query, 1, "nod", list(start.values()), [0, 0, 0], 1.0).cost
    shared, fits = fitter.fit_all(query, 1, "nod", start["phase"], direction_of(start["azimuth"], start["elevation"]),
                                  [0, 1, 2])
    assert [f.class_index for f in fits] == [0, 1, 2]
    assert shared.cost < 0.5 * start_cost
    best = min(fits, key=lambda f: f.cost)
    assert best.class_index == 1 and all(f.cost > 2 * best.cost for f in fits if f is not best)
    true_direction = direction_of(truth["azimuth"], truth["elevation"])
    start_error = np.arccos(np.clip(direction_of(start["azimuth"], start["elevation"]) @ true_direction, -1, 1))
    assert np.arccos(np.clip(best.direction @ true_direction, -1, 1)) < 0.8 * start_error
    # The posed meshes were one query's: none is kept.
    assert not fitter.silhouettes._posed


def test_fit_parameters_are_checked():
    for bad in (dict(pose_min_scale=0.0), dict(class_min_scale=1.5), dict(elevation_limits_deg=(10.0, -10.0)),
                dict(elevation_step_deg=0.0), dict(max_classes=0)):
        with pytest.raises(ConfigError):
            FitParams(**bad)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_the_expected_posterior_of_the_truth_runs_from_no_information_to_certainty(seed):
    from fd_active_recog.classes.active import expected_correct

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    pi = rng.dirichlet(np.ones(n))
    cost = rng.uniform(0, 0.2, (n, n))
    cost = np.triu(cost, 1) + np.triu(cost, 1).T
    value = expected_correct(pi, cost, 0.03)
    # Identical predictions leave the first view's posterior: sum pi_h^2; far apart ones settle it.
    assert expected_correct(pi, np.zeros((n, n)), 0.03) == pytest.approx(float((pi**2).sum()))
    assert expected_correct(pi, 10.0 * (1 - np.eye(n)), 0.03) == pytest.approx(1.0)
    assert float((pi**2).sum()) - 1e-12 <= value <= 1.0 + 1e-12
    # Moving two predictions further apart never lowers it.
    i, j = rng.choice(n, 2, replace=False)
    wider = cost.copy()
    wider[i, j] = wider[j, i] = cost[i, j] + 0.05
    assert expected_correct(pi, wider, 0.03) >= value - 1e-12
