"""2D baselines of method C (paper 002 section 4.2): shape context, inner-distance shape context, HoSC."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fd_active_recog.classes.shape_context import (
    Codebook,
    chi2_distance,
    contour_points,
    inner_distance_shape_contexts,
    inner_distances,
    log_polar_histograms,
    shape_contexts,
    visibility,
)
from fd_active_recog.errors import ConfigError, ImageError


def ellipse_mask(angle=25.0, size=128):
    m = np.zeros((size, size), np.uint8)
    cv2.ellipse(m, (64, 64), (45, 25), angle, 0, 360, 1, -1)
    return m


def u_mask(size=128):
    m = np.zeros((size, size), np.uint8)
    cv2.rectangle(m, (20, 20), (108, 108), 1, -1)
    cv2.rectangle(m, (50, 20), (78, 90), 0, -1)  # the slot between the two arms
    return m


def euclid(P):
    d = P[None] - P[:, None]
    return np.hypot(d[..., 0], d[..., 1])


def test_contour_points_are_even_and_on_the_boundary():
    m = ellipse_mask()
    P = contour_points(m, 100)
    assert P.shape == (100, 2)
    steps = np.linalg.norm(np.diff(np.vstack([P, P[:1]]), axis=0), axis=1)
    assert steps.std() < 0.1 * steps.mean()
    dist = cv2.distanceTransform(m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    assert dist[np.rint(P[:, 1]).astype(int), np.rint(P[:, 0]).astype(int)].max() <= 1.5


def test_shape_context_rows_count_the_other_points():
    P = contour_points(ellipse_mask(), 100)
    S = shape_contexts(P)
    assert S.shape == (100, 60)
    np.testing.assert_array_equal(S.sum(1), 99)  # counts: every other point lands in one bin
    Sn = shape_contexts(P, normalise=True)
    np.testing.assert_allclose(Sn.sum(1), 1.0)  # normalised: rows sum to 1
    assert shape_contexts(P, n_radial=3, n_angular=8).shape == (100, 24)


def test_shape_context_is_translation_and_scale_invariant(rng):
    P = contour_points(ellipse_mask(31.0), 100) + rng.normal(0, 0.05, (100, 2))
    S = shape_contexts(P)
    for scale, shift in ((1.0, (13.7, -4.2)), (2.5, (0.0, 0.0)), (0.37, (-50.3, 22.9))):
        T = shape_contexts(P * scale + shift)
        moved = np.abs(T - S).sum() / 2  # points that changed bin (float rounding at a bin edge only)
        assert moved <= 2, (scale, shift, moved)
    # a silhouette drawn twice as large gives near-equal histograms too
    big = np.zeros((256, 256), np.uint8)
    cv2.ellipse(big, (128, 128), (90, 50), 31.0, 0, 360, 1, -1)
    Q = contour_points(big, 100)
    s1 = shape_contexts(contour_points(ellipse_mask(31.0), 100), normalise=True)
    s2 = shape_contexts(Q, normalise=True)
    assert np.mean(chi2_distance(s1, s2)) < 0.1


def test_hand_made_histogram():
    # three points on a line: from 0, point 1 at r = d/mean to the right, point 2 twice as far
    P = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    S = shape_contexts(P, n_radial=5, n_angular=4)
    mean = (1 + 1 + 2) * 2 / 6
    edges = np.geomspace(0.125, 2.0, 6)
    ring = np.searchsorted(edges[1:-1], np.array([1.0, 2.0]) / mean, side="right")
    expect = np.zeros(20)
    expect[ring * 4 + 0] += 1  # both lie at angle 0
    np.testing.assert_array_equal(S[0], expect)
    assert S[2, ring[0] * 4 + 2] == 1  # from point 2, point 1 is at angle pi


def test_inner_distance_is_euclidean_on_a_convex_shape():
    for m in (ellipse_mask(), np.pad(np.ones((60, 40), np.uint8), 20)):
        P = contour_points(m, 100)
        D, A = inner_distances(P, m)
        np.testing.assert_allclose(D, euclid(P), atol=1e-9)
        d = P[None] - P[:, None]
        direct = np.arctan2(d[..., 1], d[..., 0])
        off = ~np.eye(100, dtype=bool)
        np.testing.assert_allclose(np.cos(A[off]), np.cos(direct[off]), atol=1e-9)
        np.testing.assert_allclose(np.sin(A[off]), np.sin(direct[off]), atol=1e-9)
        np.testing.assert_array_equal(inner_distance_shape_contexts(P, m), shape_contexts(P))


def test_inner_distance_exceeds_euclidean_across_a_concavity():
    m = u_mask()
    P = contour_points(m, 100)
    D, A = inner_distances(P, m)
    E = euclid(P)
    assert (D >= E - 1e-9).all()
    np.testing.assert_allclose(D, D.T)
    left = np.flatnonzero((P[:, 0] < 50) & (P[:, 1] < 30))  # the top of the left arm
    right = np.flatnonzero((P[:, 0] > 78) & (P[:, 1] < 30))  # the top of the right arm
    assert len(left) and len(right)
    across = D[np.ix_(left, right)]
    assert (across > E[np.ix_(left, right)] + 50).all()  # the path goes down round the slot's bottom (y = 90)
    assert (across > 2 * (90 - 30)).all()
    V = visibility(P, m)
    assert not V[np.ix_(left, right)].any()
    # the first step from the top of the left arm to the right arm goes down (image y grows), not across
    i, j = left[0], right[0]
    assert np.sin(A[i, j]) > 0.5
    H = inner_distance_shape_contexts(P, m)
    assert H.shape == (100, 60) and (H.sum(1) == 99).all()
    assert not np.array_equal(H, shape_contexts(P))
    R = inner_distance_shape_contexts(P, m, relative=True, normalise=True)
    np.testing.assert_allclose(R.sum(1), 1.0)


def test_relative_inner_angle_is_rotation_invariant():
    m = ellipse_mask()
    P = contour_points(m, 60)
    M = cv2.getRotationMatrix2D((64, 64), 40.0, 1.0)
    mr = cv2.warpAffine(m, M, (128, 128), flags=cv2.INTER_NEAREST)
    Pr = P @ M[:, :2].T + M[:, 2]
    a = inner_distance_shape_contexts(P, m, relative=True, normalise=True)
    b = inner_distance_shape_contexts(Pr, mr, relative=True, normalise=True)
    absolute = inner_distance_shape_contexts(Pr, mr, normalise=True)
    assert np.mean(chi2_distance(a, b)) < 0.05 < np.mean(chi2_distance(a, absolute))


def test_codebook_is_deterministic_and_histograms_sum_to_one(rng):
    X = np.vstack([shape_contexts(contour_points(ellipse_mask(a), 100)) for a in (0, 30, 60, 90)])
    X = np.vstack([X, shape_contexts(contour_points(u_mask(), 100))])
    a = Codebook.fit(X, k=20, seed=7)
    b = Codebook.fit(X, k=20, seed=7)
    assert a.k == 20 and a.centres.shape == (20, 60)
    np.testing.assert_array_equal(a.centres, b.centres)
    h = a.histogram(X[:100])
    assert h.shape == (20,) and h.sum() == pytest.approx(1.0) and (h >= 0).all()
    hs = a.histogram(X[:100], soft=5.0)
    assert hs.sum() == pytest.approx(1.0) and (hs > 0).sum() >= (h > 0).sum()
    np.testing.assert_array_equal(a.centres[a.assign(a.centres)], a.centres)
    assert not np.array_equal(Codebook.fit(X, k=20, seed=8).centres, a.centres)
    with pytest.raises(ConfigError):
        Codebook.fit(X[:5], k=10)
    with pytest.raises(ConfigError):
        a.histogram(np.zeros((3, 7)))


def test_chi2_distance():
    h = np.array([0.5, 0.25, 0.25, 0.0])
    g = np.array([0.0, 0.25, 0.25, 0.5])
    assert chi2_distance(h, h) == 0.0
    assert chi2_distance(h, g) == pytest.approx(0.5 * (0.25 / 0.5 + 0.25 / 0.5))
    assert chi2_distance(h, g) == chi2_distance(g, h)
    H = np.stack([h, g, h])
    np.testing.assert_allclose(chi2_distance(H, h), [0.0, 0.5, 0.0])


def test_bad_inputs():
    with pytest.raises(ImageError, match="empty"):
        contour_points(np.zeros((20, 20)))
    with pytest.raises(ImageError, match="coincide"):
        shape_contexts(np.zeros((5, 2)))
    with pytest.raises(ConfigError):
        shape_contexts(np.zeros((1, 2)))
    with pytest.raises(ConfigError):
        log_polar_histograms(np.ones((3, 3)), np.zeros((3, 3)), r_inner=2.0, r_outer=1.0)
    with pytest.raises(ImageError, match="empty"):
        inner_distances(np.array([[1.0, 1.0], [3.0, 3.0]]), np.zeros((8, 8)))
