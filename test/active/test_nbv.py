"""Next-best-view planning: (12)-(18), the baselines, confirming views, reachability."""


import numpy as np
import pytest
from active_helpers import (
    model,
    tracker_with,
    tracker_with_none,
)

from fd_active_recog.active.cue import Hypothesis, View
from fd_active_recog.active.episodes import Truth, VirtualCamera
from fd_active_recog.active.nbv import (
    Planner,
    PlannerKind,
    PlannerParams,
    Reachability,
    align_sphere,
    alignment_rotation,
    camera_pose,
)
from fd_active_recog.errors import ConfigError
from fd_active_recog.geometry.frames import look_at_rotation, rotation_between
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.silhouette.cue import SilhouetteCue


def test_alignment_rotation_maps_the_model_viewpoint_onto_the_camera():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        phi = rng.uniform(-np.pi, np.pi)
        R1 = alignment_rotation(a, b, phi)
        np.testing.assert_allclose(R1 @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-12)
        np.testing.assert_allclose(R1.T @ R1, np.eye(3), atol=1e-12)
        # the swing (13) turns about v: points on v stay, others turn by phi
        R0 = alignment_rotation(a, b, 0.0)
        np.testing.assert_allclose(R1 @ R0.T @ b, b, atol=1e-12)
    np.testing.assert_allclose(alignment_rotation([0, 0, 1], [0, 0, 1], 0.0), np.eye(3), atol=1e-12)
    R = alignment_rotation([1, 0, 0], [0, 1, 0], 0.0)  # a quarter turn about z
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    pts = rng.normal(size=(10, 3))
    np.testing.assert_allclose(np.linalg.norm(align_sphere(pts, R), axis=1), np.linalg.norm(pts, axis=1))


def test_nbv_takes_the_argmax_over_reachable_views_only(active_db):
    names = active_db.object_names
    # sphere vs cylinder with its axis along world x: they differ most seen from the side (+-y, +-z)
    R_axis_x = rotation_between(np.array([0, 0, 1.0]), np.array([1.0, 0, 0]))
    hyps = [Hypothesis(names.index("sphere"), "sphere", np.eye(3), np.zeros(3)),
            Hypothesis(names.index("cylinder"), "cylinder", R_axis_x, np.zeros(3))]
    tr = tracker_with(active_db, hyps)
    sphere = view_sphere_for_count(320)
    free = Planner("nbv", sphere, Reachability(elevation_min_deg=-90, elevation_max_deg=90))
    plan = free.plan(tr, [np.array([1.0, 0, 0])], np.array([1.0, 0, 0]))
    along_axis = int(np.argmax(sphere.directions @ [1.0, 0, 0]))
    assert plan.energy >= 0.9 * plan.energies.max()  # (18), up to the tie tolerance
    assert plan.energies[along_axis] < 0.2 * plan.energy  # end-on both are discs
    assert abs(plan.direction[0]) < 0.9
    limited = Planner("nbv", sphere, Reachability(elevation_min_deg=-90, elevation_max_deg=90,
                                                  azimuth_min_deg=-20, azimuth_max_deg=20))
    plan = limited.plan(tr, [np.array([1.0, 0, 0])], np.array([1.0, 0, 0]))
    az = np.degrees(np.arctan2(plan.direction[1], plan.direction[0]))
    assert -20 <= az <= 20
    E = plan.energies
    assert (E[~limited.reachability.mask(sphere.directions)] == -1).all()
    assert plan.energy >= 0.9 * E.max()


def test_baselines_pick_reachable_unvisited_views(active_db):
    sphere = view_sphere_for_count(80)
    reach = Reachability(elevation_min_deg=20, elevation_max_deg=70)
    tr = tracker_with(active_db, [])
    visited = [sphere.directions[0]]
    for kind in ("random", "fixed"):
        plan = Planner(kind, sphere, reach, seed=3).plan(tr, visited, visited[0])
        assert reach.mask(plan.direction[None])[0]
        assert plan.direction @ visited[0] < np.cos(np.radians(5))
    a = Planner("fixed", sphere, reach).plan(tr, visited, visited[0]).direction
    b = Planner("fixed", sphere, reach).plan(tr, visited, visited[0]).direction
    np.testing.assert_array_equal(a, b)


def test_an_ambiguous_pair_is_resolved_by_the_planned_view(active_db, active_models, camera):
    names = active_db.object_names
    first = np.array([0.0, 0.0, 1.0])
    # A sphere, and a cylinder whose axis points at the first camera: both discs from there.
    sph = Hypothesis(names.index("sphere"), "sphere", np.eye(3), np.zeros(3))
    cyl = Hypothesis(names.index("cylinder"), "cylinder", np.eye(3), np.zeros(3))
    tr = tracker_with(active_db, [sph, cyl])
    planner = Planner("nbv", view_sphere_for_count(320), Reachability(elevation_min_deg=-90, elevation_max_deg=90))
    plan = planner.plan(tr, [first], first)
    assert plan.separable_pairs == 1 and plan.direction @ first < 0.9
    # The true object is the cylinder: the planned view shows its side, and the scores say so.
    cylinder = model(active_models, "cylinder")
    vcam = VirtualCamera(Truth(cylinder, np.eye(4)), camera, Reachability(elevation_min_deg=-90),
                         np.random.default_rng(0))
    image, T = vcam.capture(camera_pose(np.zeros(3), plan.direction, 0.45))
    evidence = SilhouetteCue(active_db).propose(View(image, camera, T)).evidence
    costs = tr.view_cost([sph, cyl], [evidence])
    assert costs[1] + 10 < costs[0]


def test_the_oracle_separates_the_truth_from_the_strongest_wrong_hypothesis(active_db):
    names = active_db.object_names
    sphere = view_sphere_for_count(320)
    # The truth is the cylinder, axis along world z; alive: a sphere (best ranked) and the
    # cylinder itself (the true pose, never the pair to separate).
    truth = Hypothesis(names.index("cylinder"), "cylinder", np.eye(3), np.zeros(3))
    hyps = [Hypothesis(names.index("sphere"), "sphere", np.eye(3), np.zeros(3)),
            Hypothesis(names.index("cylinder"), "cylinder", np.eye(3), np.zeros(3))]
    reach = Reachability(elevation_min_deg=-90, elevation_max_deg=90, azimuth_min_deg=-90, azimuth_max_deg=90)
    oracle = Planner("oracle", sphere, reach)
    current = np.array([0.0, 0.0, 1.0])  # end-on: both are discs
    with pytest.raises(ConfigError, match="ground truth"):
        oracle.plan(tracker_with(active_db, hyps), [current], current)
    oracle.set_truth(truth)
    plan = oracle.plan(tracker_with(active_db, hyps), [current], current)
    assert reach.mask(plan.direction[None])[0]  # never an unreachable view
    cand = oracle.candidates([current])
    pair = tracker_with(active_db, hyps).pair_energy([truth, hyps[0]], sphere.directions[cand])[0, 1]
    picked = int(np.argmax(sphere.directions[cand] @ plan.direction))
    assert pair[picked] >= (1 - oracle.params.tie_tolerance) * pair.max() > 0  # the pair's best view, up to ties
    assert abs(plan.direction[2]) < 0.9  # not end-on, where a cylinder is a disc
    # With no wrong hypothesis left it chooses as nbv does.
    alone = tracker_with(active_db, hyps[1:])
    nbv = Planner("nbv", sphere, reach)
    np.testing.assert_array_equal(oracle.plan(alone, [current], current).direction,
                                  nbv.plan(alone, [current], current).direction)


def test_the_oracle_is_offered_offline_only():
    from fd_active_recog.active.nbv import ONLINE_PLANNERS
    from fd_active_recog.cli import main

    assert PlannerKind.ORACLE not in ONLINE_PLANNERS and set(ONLINE_PLANNERS) | {PlannerKind.ORACLE} == set(PlannerKind)
    assert main(["demo", "--planner", "oracle"]) == 2


def test_the_confirming_view_is_reachable_and_at_the_set_angle():
    sphere = view_sphere_for_count(320)
    reach = Reachability(elevation_min_deg=10, elevation_max_deg=85)
    current = np.array([0.0, 0.6, 0.8])
    for kind in PlannerKind:
        plan = Planner(kind, sphere, reach).confirm([current], current)
        assert reach.mask(plan.direction[None])[0]
    d = Planner("nbv", sphere, reach, PlannerParams(confirm_angle_deg=40.0)).confirm([current], current).direction
    assert abs(np.degrees(np.arccos(d @ current)) - 40.0) < 8
    nowhere = Planner("nbv", sphere, Reachability(table=(tuple(current),), table_tolerance_deg=3.0))
    assert nowhere.confirm([current], current).reason == "no_reachable_view"


def test_camera_pose_looks_at_the_centre():
    T = camera_pose(np.array([0.1, 0.2, 0.0]), np.array([0, 0, 1.0]), 0.5)
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.2, 0.5])
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(look_at_rotation(np.array([0, 0, -1.0])), T[:3, :3], atol=1e-12)


def test_the_move_cost_decides_between_near_equal_views():
    sphere = view_sphere_for_count(80)
    reach = Reachability(elevation_min_deg=-90, elevation_max_deg=90)
    current = sphere.directions[0]
    order = np.argsort(-(sphere.directions @ current))
    near, far = order[1], order[-1]  # the next viewpoint, and the opposite one
    cand = np.array([near, far])
    E = np.array([0.95, 1.0])  # within the 10 % tie tolerance of each other
    cheap = Planner("nbv", sphere, reach, PlannerParams(move_overhead_m=0.05))
    costly = Planner("nbv", sphere, reach, PlannerParams(move_overhead_m=100.0))
    assert cheap._nearest_of_best(cand, E, current) == near  # a short move wins when moves are cheap
    assert costly._nearest_of_best(cand, E, current) == far  # the energy wins when every move costs alike
    assert cheap._nearest_of_best(cand, np.array([0.5, 1.0]), current) == far  # no tie: the energy decides
    assert cheap._nearest_of_best(cand, np.zeros(2), current) == near  # nothing to gain: the shortest move
    with pytest.raises(ConfigError, match="move_overhead_m"):
        PlannerParams(move_overhead_m=0)


def test_planner_parameters_are_checked():
    with pytest.raises(ConfigError):
        Reachability(elevation_min_deg=50, elevation_max_deg=10)
    with pytest.raises(ConfigError):
        Planner("greedy", view_sphere_for_count(80), Reachability())
    sphere = view_sphere_for_count(80)
    nowhere = Planner("nbv", sphere, Reachability(elevation_min_deg=89.9, elevation_max_deg=90))
    plan = nowhere.plan(tracker_with_none(), [], np.array([0, 0, 1.0]))
    assert plan.direction is None and plan.reason == "no_reachable_view"
