"""The compiled linear-blend skinning (the inner loop of posing a body)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fd_active_recog.classes.kinematics import skin_vertices


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_the_compiled_skinning_is_linear_blend_skinning(seed):
    rng = np.random.default_rng(seed)
    V, K, B = int(rng.integers(1, 40)), int(rng.integers(1, 5)), int(rng.integers(1, 6))
    vertices = rng.normal(size=(V, 3))
    index = rng.integers(0, B, (V, K))
    weight = rng.uniform(0, 1, (V, K)) * (rng.uniform(size=(V, K)) > 0.3)
    mats = np.tile(np.eye(4), (B, 1, 1))
    mats[:, :3, :] = rng.normal(size=(B, 3, 4))
    # v' = sum_k w_k S_{b_k} [v; 1]
    expected = np.einsum("vk,vkij,vj->vi", weight, mats[index][:, :, :3, :], np.c_[vertices, np.ones(V)])
    np.testing.assert_allclose(skin_vertices(vertices, index, weight, mats), expected, atol=1e-12)
    # float32, int32 and Fortran-ordered inputs are converted, not misread
    np.testing.assert_allclose(skin_vertices(np.asfortranarray(vertices.astype(np.float32)), index.astype(np.int32),
                                             np.asfortranarray(weight), mats), expected, atol=1e-5)


def test_bad_skinning_inputs_are_refused_before_the_unchecked_loop():
    v, w, mats = np.zeros((4, 3)), np.ones((4, 2)), np.tile(np.eye(4), (3, 1, 1))
    with pytest.raises(ValueError, match="bone indices"):
        skin_vertices(v, np.full((4, 2), 3), w, mats)
    with pytest.raises(ValueError, match="bone indices"):
        skin_vertices(v, np.full((4, 2), -1), w, mats)
    with pytest.raises(ValueError, match="skinning needs"):
        skin_vertices(v[:3], np.zeros((4, 2), int), w, mats)
