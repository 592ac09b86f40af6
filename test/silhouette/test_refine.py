"""6-DoF silhouette refinement: a known distance is held, the pattern search and its budget."""


import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fd_active_recog.geometry.frames import make_transform
from fd_active_recog.objects.render import render_model_silhouette
from fd_active_recog.silhouette.refine import ObservedView, RefineParams, keep_distance, pattern_search, refine_pose


@settings(max_examples=30, deadline=None)
@given(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(0.1, 2.0), st.floats(0.2, 1.5))
def test_keep_distance_moves_along_the_viewing_ray(x, y, z, distance):
    T_world_cam = make_transform(Rotation.from_euler("xyz", [0.3, -0.2, 0.1]).as_matrix(), [0.1, 0.2, -0.3])
    T = make_transform(np.eye(3), T_world_cam[:3, 3] + [x, y, z])
    moved = keep_distance(T, T_world_cam, distance)
    ray, new_ray = T[:3, 3] - T_world_cam[:3, 3], moved[:3, 3] - T_world_cam[:3, 3]
    assert np.linalg.norm(new_ray) == pytest.approx(distance)
    assert np.allclose(np.cross(ray, new_ray), 0, atol=1e-9) and ray @ new_ray > 0


def test_refinement_holds_a_known_distance(look_alikes, camera):
    # The box seen at 0.5 m; a fit that may not change the distance cannot reach full overlap
    # with a start placed at 0.6 m along the same ray, but keeps exactly 0.6 m.
    box = look_alikes[0][1]
    T_true = make_transform(Rotation.from_euler("xyz", [0.4, 0.3, 0.2]).as_matrix(), [0.02, -0.01, 0.5])
    mask = render_model_silhouette(box.vertices, box.faces, T_true, camera) > 0
    views = [ObservedView(mask, camera, np.eye(4))]
    T_fixed, _, iou_fixed = refine_pose(box.silhouette_mesh, T_true, views, RefineParams(), distance=0.6)
    assert np.linalg.norm(T_fixed[:3, 3]) == pytest.approx(0.6)
    T_free, _, iou_free = refine_pose(box.silhouette_mesh, T_true, views, RefineParams())
    assert iou_free > 0.99 > iou_fixed


@settings(max_examples=40, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.integers(1, 200))
def test_pattern_search_climbs_to_the_optimum_within_its_trial_budget(a, b, budget):
    target = np.array([a, b])
    calls = []

    def score(x):
        calls.append(x)
        return -float(np.sum((x - target) ** 2))

    def move(x, k, shrink):
        step = np.zeros(2)
        step[k // 2] = (1.0 if k % 2 == 0 else -1.0) * shrink
        return x + step

    start = np.zeros(2)
    best, value = pattern_search(start, score(start), 4, move, score, levels=12, max_trials=budget)
    assert len(calls) - 1 <= budget  # the start was scored by the caller
    assert value == pytest.approx(score(best)) and value >= -float(np.sum(target**2))
    if budget == 200:  # enough trials: the grid of the last level (1/2048) reaches the optimum
        np.testing.assert_allclose(best, target, atol=1e-3)
