"""The compiled linear-blend skinning (the inner loop of posing a body)."""

import numpy as np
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
    # float32 inputs and non-contiguous views are taken as they are given
    np.testing.assert_allclose(skin_vertices(vertices.astype(np.float32)[:, :], index, weight.astype(np.float32),
                                             mats), expected, atol=1e-5)
