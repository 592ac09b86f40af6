"""The episode engine: stop rules, confirming views, no object, reachability learnt, records."""

import json

import numpy as np
import pytest
from active_helpers import (
    end_on,
    model,
    run,
)

from fd_active_recog.active.cue import Hypothesis
from fd_active_recog.active.episodes import Truth, VirtualCamera
from fd_active_recog.active.nbv import (
    PlannerParams,
    Reachability,
    camera_pose,
)
from fd_active_recog.errors import ConfigError
from fd_active_recog.geometry.frames import rotation_between
from fd_active_recog.pipeline import ActiveParams, make_engine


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


def test_episode_parameters_are_checked():
    with pytest.raises(ConfigError):
        ActiveParams(max_views=0)
    with pytest.raises(ConfigError, match="min_views"):
        ActiveParams(min_views=0)
    with pytest.raises(ConfigError, match="unknown"):
        ActiveParams.from_dict({"max_veiws": 3})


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


def _painted_out(image: np.ndarray, corner: tuple[int, int]) -> np.ndarray:
    # The object painted over with the background, and a patch of its colour in a corner: a
    # region that is not the object.
    background = image[0, 0]
    object_pixels = np.any(np.abs(image.astype(int) - background.astype(int)) > 30, axis=2)
    colour = np.median(image[object_pixels], axis=0)
    out = image.copy()
    out[object_pixels] = background
    out[corner[0]:corner[0] + 70, corner[1]:corner[1] + 110] = colour
    return out


def test_a_region_unlike_every_prediction_is_set_aside_once_in_a_row(active_db, active_models, camera):
    engine = make_engine(active_db, ActiveParams(max_views=6), models=active_models)
    rng = np.random.default_rng(0)
    vcam = VirtualCamera(Truth(model(active_models, "bunny"), np.eye(4)), camera, Reachability(), rng)
    image, T = vcam.capture(camera_pose(np.zeros(3), np.array([0.5, 0.5, 0.7]), 0.45))
    first = engine.observe(image, camera, T)
    assert "segmentation_disagrees" not in first.flags and len(engine.seen) == 1
    image, T = vcam.capture(engine.next_view())
    second = engine.observe(_painted_out(image, (20, 20)), camera, T)
    assert second.flags["segmentation_disagrees"] and second.flags["view_set_aside"]
    assert len(engine.seen) == 1 and len(engine.tracker.hypotheses) and engine.next_view() is not None
    # A second such view in a row is taken: the hypotheses may be what is wrong.
    image, T = vcam.capture(engine.next_view())
    third = engine.observe(_painted_out(image, (350, 480)), camera, T)
    assert third.flags["segmentation_disagrees"] and not third.flags["view_set_aside"] and len(engine.seen) == 2


def test_a_right_region_passes_the_check_and_the_check_can_be_turned_off(active_db, active_models, camera):
    for enabled in (True, False):
        params = ActiveParams.from_dict({"segmentation_check": {"enabled": enabled}, "max_views": 3})
        engine = make_engine(active_db, params, models=active_models)
        vcam = VirtualCamera(Truth(model(active_models, "bunny"), np.eye(4)), camera, Reachability(),
                             np.random.default_rng(1))
        T_next = camera_pose(np.zeros(3), np.array([0.5, 0.5, 0.7]), 0.45)
        for _ in range(3):
            if T_next is None:
                break
            image, T = vcam.capture(T_next)
            step = engine.observe(image if enabled or not engine.steps else _painted_out(image, (20, 20)), camera, T)
            assert "view_set_aside" not in step.flags
            T_next = engine.next_view()
    with pytest.raises(ConfigError, match="min_overlap"):
        ActiveParams.from_dict({"segmentation_check": {"min_overlap": 1.5}})


def test_a_view_set_aside_does_not_confirm_a_settled_first_view(active_db, active_models, camera):
    engine = make_engine(active_db, ActiveParams(), models=active_models)
    vcam = VirtualCamera(Truth(model(active_models, "cylinder"), np.eye(4)), camera, Reachability(),
                         np.random.default_rng(0))
    image, T = vcam.capture(camera_pose(np.zeros(3), np.array([0.5, 0.5, 0.7]), 0.45))  # settled at once
    first = engine.observe(image, camera, T)
    assert first.plan is not None and first.plan.confirming
    image, T = vcam.capture(engine.next_view())
    second = engine.observe(_painted_out(image, (20, 20)), camera, T)
    assert second.flags["view_set_aside"] and not engine.done and engine.next_view() is not None
    image, T = vcam.capture(engine.next_view())
    engine.observe(image, camera, T)
    assert engine.done and engine.result().object == "cylinder" and len(engine.seen) == 2
