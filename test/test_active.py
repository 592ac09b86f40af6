"""Active recognition: sphere alignment, Fourier energy, planners, hypotheses, stop rules, episodes."""

import json
from pathlib import Path

import numpy as np
import pytest

from fd_active_recog.active.cue import Hypothesis, View
from fd_active_recog.active.episodes import Truth, VirtualCamera, run_episode
from fd_active_recog.active.hypotheses import HypothesisParams, HypothesisTracker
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
from fd_active_recog.geometry.frames import look_at_rotation, make_transform, rotation_between
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import load_mesh_model, model_from_entry, resolve_mesh_path
from fd_active_recog.pipeline import ActiveParams, make_engine
from fd_active_recog.silhouette.cue import SilhouetteCue, pair_energy
from fd_active_recog.silhouette.database import BuildSettings, build_database


def prim(name, **p):
    return model_from_entry({"name": name, "primitive": p}, Path("."))


@pytest.fixture(scope="module")
def active_models():
    return [
        prim("sphere", type="sphere", radius=0.05),
        prim("big_sphere", type="sphere", radius=0.08),
        prim("cylinder", type="cylinder", radius=0.05, height=0.16),
        load_mesh_model(resolve_mesh_path("pybullet_data://bunny.obj"), scale=0.09),
    ]


@pytest.fixture(scope="module")
def active_db(active_models):
    settings = BuildSettings(chi=0.5, clusters=10)
    return build_database(active_models, view_sphere_for_count(320), settings, progress=False)


def model(models, name):
    return next(m for m in models if m.name == name)


# -- (12)-(18) -----------------------------------------------------------------------------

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


def test_energy_is_symmetric_and_zero_on_the_diagonal():
    m = np.random.default_rng(1).uniform(size=(4, 7, 12))
    E = pair_energy(m, 512)
    np.testing.assert_allclose(E, np.transpose(E, (1, 0, 2)), atol=1e-7)
    np.testing.assert_allclose(E[np.arange(4), np.arange(4)], 0.0, atol=1e-7)
    expected = ((m[0, 3] - m[2, 3]) ** 2).sum() / 512  # (16)
    assert E[0, 2, 3] == pytest.approx(expected, rel=1e-5)


def tracker_with(active_db, hyps):
    tr = HypothesisTracker(active_db, [SilhouetteCue(active_db)])
    tr.hypotheses = hyps
    return tr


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


# -- episodes and stop rules -------------------------------------------------------------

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


def test_episode_records_serialise(active_db, active_models, camera):
    _, out = run(active_db, active_models, camera, "cylinder", np.array([0.5, 0.3, 0.8]), max_views=3)
    doc = json.loads(json.dumps(out.result.to_json()))
    assert doc["views"] == len(doc["steps"]) and doc["stop_reason"]
    for step in doc["steps"]:
        assert {"hypotheses", "classes", "plan", "timings_ms", "T_world_cam"} <= set(step)


def test_stop_rule_max_views(active_db, active_models, camera):
    start = np.array([0.3, 0.2, 0.93])
    _, out = run(active_db, active_models, camera, "cylinder", start, end_on(start), max_views=1)
    assert out.result.stop_reason == "max_views" and out.result.views == 1


def test_stop_rule_single_hypothesis(active_db, active_models, camera):
    _, out = run(active_db, active_models, camera, "bunny", np.array([1.0, 0.0, 0.3]), min_views=1)
    assert out.result.object == "bunny" and out.result.stop_reason in ("single_hypothesis", "confidence_margin")


def test_a_settled_first_view_is_confirmed_from_a_second(active_db, active_models, camera):
    start = np.array([0.5, 0.5, 0.7])  # the cylinder from the side: settled by the first view
    _, once = run(active_db, active_models, camera, "cylinder", start, min_views=1)
    assert once.result.views == 1 and once.result.stop_reason == "single_hypothesis"
    _, out = run(active_db, active_models, camera, "cylinder", start)
    assert out.result.views == 2 and out.result.object == "cylinder"
    assert out.result.steps[0].plan.confirming and out.result.steps[0].plan.energy is None
    first, second = (s.T_world_cam[:3, 3] / np.linalg.norm(s.T_world_cam[:3, 3]) for s in out.result.steps[:2])
    assert abs(np.degrees(np.arccos(first @ second)) - PlannerParams().confirm_angle_deg) < 10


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


def test_stop_rule_indistinguishable(active_db, active_models, camera):
    # Two spheres of different size and no size cue: no view can ever tell them apart.
    _, out = run(active_db, active_models, camera, "big_sphere", np.array([0.5, 0.5, 0.7]))
    assert out.result.stop_reason in ("indistinguishable", "single_hypothesis")
    assert out.result.object in ("sphere", "big_sphere")
    if out.result.stop_reason == "indistinguishable":  # two objects left: not a settled answer
        assert not out.result.success


def test_stop_rule_no_reachable_view(active_db, active_models, camera):
    start = np.array([0.3, 0.2, 0.93])
    only = tuple(tuple(x) for x in [start / np.linalg.norm(start)])
    _, out = run(active_db, active_models, camera, "cylinder", start, end_on(start),
                 reachability=Reachability(table=only, table_tolerance_deg=3.0))
    assert out.result.stop_reason == "no_reachable_view"


def test_no_object_in_view(active_db, camera):
    engine = make_engine(active_db)
    step = engine.observe(np.full((480, 640, 3), 40, np.uint8), camera, camera_pose(np.zeros(3), [0, 0, 1.0], 0.45))
    assert step.stop_reason == "no_object" and engine.next_view() is None
    assert engine.result().object is None and not engine.result().success
    with pytest.raises(ConfigError, match="already finished"):
        engine.observe(np.full((480, 640, 3), 40, np.uint8), camera, camera_pose(np.zeros(3), [0, 0, 1.0], 0.45))


def test_an_arm_that_stops_short_teaches_reachability(active_db, active_models, camera):
    engine = make_engine(active_db, ActiveParams())
    rng = np.random.default_rng(0)
    vcam = VirtualCamera(Truth(model(active_models, "bunny"), np.eye(4)), camera, Reachability(), rng)
    image, T = vcam.capture(camera_pose(np.zeros(3), np.array([0.5, 0.5, 0.7]), 0.45))
    engine.observe(image, camera, T)
    engine.requested = np.array([0.0, -0.6, 0.8])  # what the engine asked for last
    engine.learn_reachability(camera_pose(np.zeros(3), np.array([0.6, 0.0, 0.8]), 0.45))  # where the arm got
    assert len(engine.reachability.blocked) == 1
    assert not engine.reachability.mask(np.array([[0.0, -0.6, 0.8]]))[0]
    engine.learn_reachability(camera_pose(np.zeros(3), np.array([0.0, -0.6, 0.8]), 0.45))  # arrived: nothing new
    assert len(engine.reachability.blocked) == 1


def test_bad_configurations():
    with pytest.raises(ConfigError):
        ActiveParams(max_views=0)
    with pytest.raises(ConfigError, match="min_views"):
        ActiveParams(min_views=0)
    with pytest.raises(ConfigError):
        Reachability(elevation_min_deg=50, elevation_max_deg=10)
    with pytest.raises(ConfigError):
        Planner("greedy", view_sphere_for_count(80), Reachability())
    with pytest.raises(ConfigError, match="unknown"):
        ActiveParams.from_dict({"max_veiws": 3})
    sphere = view_sphere_for_count(80)
    nowhere = Planner("nbv", sphere, Reachability(elevation_min_deg=89.9, elevation_max_deg=90))
    plan = nowhere.plan(tracker_with_none(), [], np.array([0, 0, 1.0]))
    assert plan.direction is None and plan.reason == "no_reachable_view"


def tracker_with_none():
    class Empty:
        hypotheses = []

        def classes(self, directions):
            return []

    return Empty()


def test_camera_pose_looks_at_the_centre():
    T = camera_pose(np.array([0.1, 0.2, 0.0]), np.array([0, 0, 1.0]), 0.5)
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.2, 0.5])
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(look_at_rotation(np.array([0, 0, -1.0])), T[:3, :3], atol=1e-12)


def bunny_camera(active_models, camera):
    """A virtual camera around the bunny in the identity pose, every direction reachable."""
    return VirtualCamera(Truth(model(active_models, "bunny"), np.eye(4)), camera,
                         Reachability(elevation_min_deg=-90), np.random.default_rng(2))


def observe_view(active_db, camera, vcam, direction):
    """(camera pose, the silhouette cue's evidence as one view's evidence list, its candidates)."""
    image, T = vcam.capture(camera_pose(np.zeros(3), direction / np.linalg.norm(direction), 0.45))
    proposal = SilhouetteCue(active_db).propose(View(image, camera, T))
    return T, [proposal.evidence], proposal.candidates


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


def test_poses_of_one_object_that_no_view_separates_are_a_settled_answer(active_db):
    names = active_db.object_names
    tilted = rotation_between(np.array([0, 0, 1.0]), np.array([1.0, 0, 0]))

    def answer(second: str) -> bool:
        engine = make_engine(active_db, ActiveParams(final_refine=False))
        engine.tracker.hypotheses = [
            Hypothesis(names.index("cylinder"), "cylinder", np.eye(3), np.zeros(3), costs=[0.1]),
            Hypothesis(names.index(second), second, tilted, np.zeros(3), costs=[0.3]),
        ]
        engine.stop_reason = "indistinguishable"
        return engine.result().success

    assert answer("cylinder")  # two poses of the cylinder: the object is settled
    assert not answer("bunny")  # two objects: it is not
