"""Distances (1)-(4), the symmetric form (6) and the class distance (5)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fd_active_recog.depth.distances import Distance, class_distance, distance, pairwise

hist = arrays(np.float64, (3, 12), elements=st.floats(0, 100))


@given(hist, hist)
@settings(max_examples=60, deadline=None)
def test_distances_are_metrics_on_histograms(P, Q):
    for kind in Distance:
        D = pairwise(kind, P, Q)
        assert D.shape == (3, 3) and np.all(D >= -1e-9)
        assert np.allclose(D, pairwise(kind, Q, P).T, atol=1e-6)
        assert np.allclose(np.diag(pairwise(kind, P, P)), 0, atol=1e-5)


def test_base_distances_match_their_formulas():
    p, q = np.array([1.0, 2.0, 0.0, 5.0]), np.array([2.0, 0.0, 0.0, 1.0])
    assert distance("l1", p, q) == pytest.approx(1 + 2 + 4)
    assert distance("l2", p, q) == pytest.approx(np.sqrt(1 + 4 + 16))
    assert distance("chi2", p, q) == pytest.approx(1 / 3 + 4 / 2 + 16 / 6)
    h = np.sqrt(np.sum((np.sqrt(p) - np.sqrt(q)) ** 2)) / np.sqrt(2)
    assert distance("hellinger", p, q) == pytest.approx(h)
    # (6) of a symmetric base distance is sqrt(2) times it.
    assert pairwise("l1", p, q)[0, 0] == pytest.approx(np.sqrt(2) * 7)


def test_class_distance_is_the_minimum_over_views(rng):
    obj = rng.uniform(0, 1, (2, 8))
    views = rng.uniform(0, 1, (10, 8))
    owner = np.array([0, 0, 1, 1, 1, 2, 2, 2, 2, 0])
    d = class_distance("l1", obj, views, owner, 4)
    D = pairwise("l1", obj, views)
    for m in range(3):
        assert d[m] == pytest.approx(D[:, owner == m].min())
    assert d[3] == np.inf  # a model with no views is never the answer
