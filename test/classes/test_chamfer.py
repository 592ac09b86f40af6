"""Oriented chamfer matching (method C, paper 002 eqs. (5), (9); Shotton et al. 2008)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from mask_shapes import blobs

from fd_active_recog.classes.chamfer import (
    OrientedDistanceTransform,
    _orientation_difference,
    chamfer_likelihood,
    edge_orientations,
    mask_chamfer,
    orientation_channels,
    oriented_chamfer,
    oriented_chamfer_to_edges,
    stack_templates,
)
from fd_active_recog.errors import ConfigError, ImageError


def rect_mask(x0, y0, x1, y1, size=128):
    m = np.zeros((size, size), np.uint8)
    cv2.rectangle(m, (x0, y0), (x1, y1), 1, -1)
    return m


def blob_mask(size=128):
    m = np.zeros((size, size), np.uint8)
    cv2.ellipse(m, (64, 60), (40, 22), 25, 0, 360, 1, -1)
    cv2.circle(m, (40, 90), 15, 1, -1)
    return m


def test_edge_orientations_of_a_rectangle_and_a_disc():
    pts, phi = edge_orientations(rect_mask(30, 40, 90, 80))
    assert pts.shape == (len(phi), 2) and ((phi >= 0) & (phi < np.pi)).all()
    x, y = pts.T
    top = (y == 40) & (x > 35) & (x < 85)
    side = (x == 30) & (y > 45) & (y < 75)
    assert top.sum() > 40 and side.sum() > 20
    np.testing.assert_allclose(phi[top], 0.0, atol=1e-12)
    np.testing.assert_allclose(phi[side], np.pi / 2, atol=1e-12)
    disc = np.zeros((128, 128), np.uint8)
    cv2.circle(disc, (64, 64), 40, 1, -1)
    pts, phi = edge_orientations(disc)
    tangent = np.mod(np.arctan2(pts[:, 1] - 64, pts[:, 0] - 64) + np.pi / 2, np.pi)
    diff = np.mod(np.abs(phi - tangent), np.pi)
    assert np.minimum(diff, np.pi - diff).max() < np.deg2rad(12)


def test_channels_are_brute_force_distances_to_binned_edges():
    m = np.zeros((40, 50), np.uint8)
    cv2.ellipse(m, (25, 20), (15, 9), 30, 0, 360, 1, -1)
    odt = OrientedDistanceTransform.of(m, channels=8)
    assert odt.channels.shape == (8, 40, 50) and odt.channels.dtype == np.float32 and odt.shape == (40, 50)
    pts, phi = edge_orientations(m)
    chan = orientation_channels(phi, 8)
    yy, xx = np.mgrid[:40, :50]
    grid = np.column_stack([xx.ravel(), yy.ravel()]).astype(float)
    d_all = np.linalg.norm(grid[:, None] - pts[None], axis=2)
    np.testing.assert_allclose(odt.distance.ravel(), d_all.min(1), atol=1e-3)
    for c in range(8):
        if (chan == c).any():
            np.testing.assert_allclose(odt.channels[c].ravel(), d_all[:, chan == c].min(1), atol=1e-3)
    # the nearest-edge orientation map holds the orientation of one of the nearest edge points
    got = odt.nearest_angle.ravel()
    tied = np.isclose(d_all, d_all.min(1, keepdims=True), atol=1e-6)
    assert all(np.isclose(phi[tied[k]], got[k], atol=1e-6).any() for k in range(0, len(grid), 7))


def test_overlap_puts_border_edges_in_both_channels():
    m = blob_mask()
    plain = OrientedDistanceTransform.of(m, overlap=0.0)
    wide = OrientedDistanceTransform.of(m, overlap=0.15)
    assert (wide.channels <= plain.channels).all() and (wide.channels < plain.channels).any()
    with pytest.raises(ConfigError):
        OrientedDistanceTransform.of(m, overlap=0.3)


def test_identical_masks_cost_zero():
    m = blob_mask()
    pts, phi = edge_orientations(m)
    odt = OrientedDistanceTransform.of(m)
    assert oriented_chamfer(pts, phi, odt) < 1e-6
    assert mask_chamfer(m, m) < 1e-6


def test_cost_grows_with_shift():
    m = blob_mask()
    odt = OrientedDistanceTransform.of(m)
    pts, phi = edge_orientations(m)
    shifts = [0, 1, 2, 4, 8, 12]
    for kw in ({}, {"lam": 0.0, "spread": None}, {"lam": 0.3, "spread": 0}):
        costs = [oriented_chamfer(pts + [s, 0.6 * s], phi, odt, **kw) for s in shifts]
        assert np.all(np.diff(costs) > 0), (kw, costs)
    masks = [mask_chamfer(m, np.roll(m, s, axis=1)) for s in shifts]
    assert np.all(np.diff(masks) > 0)
    # the plain truncated chamfer of a pure translation of a straight edge is shift / tau
    r = rect_mask(30, 30, 90, 90)
    p, f = edge_orientations(r)
    top = (p[:, 1] == 30) & (p[:, 0] >= 40) & (p[:, 0] <= 80)  # away from the corners
    c = oriented_chamfer(p[top] + [0, 5], f[top], OrientedDistanceTransform.of(r), lam=0.0, spread=None, tau=20)
    assert c == pytest.approx(5 / 20, abs=1e-3)


def test_rotated_elongated_shape_costs_more_with_orientation():
    bar = rect_mask(59, 34, 69, 94)  # 11 x 61 vertical bar
    rot = rect_mask(34, 59, 94, 69)  # the same bar turned by 90 degrees about the centre
    odt = OrientedDistanceTransform.of(bar)
    p, f = edge_orientations(rot)
    plain = oriented_chamfer(p, f, odt, lam=0.0, spread=None)
    oriented = oriented_chamfer(p, f, odt)
    assert oriented > plain + 0.1
    assert oriented_chamfer(p, f, odt, lam=0.0) > plain  # orientation channels alone already add cost
    assert oriented_chamfer(p, f, odt, lam=0.5, spread=None) > plain  # so does the orientation term alone
    assert mask_chamfer(bar, rot) > mask_chamfer(bar, rot, lam=0.0, spread=None)


def test_batch_equals_one_by_one(rng):
    q = blob_mask()
    odt = OrientedDistanceTransform.of(q)
    templates = []
    for _ in range(7):
        m = np.zeros((128, 128), np.uint8)
        cv2.ellipse(m, (int(rng.integers(40, 90)), int(rng.integers(40, 90))),
                    (int(rng.integers(10, 40)), int(rng.integers(8, 25))), float(rng.uniform(0, 180)), 0, 360, 1, -1)
        p, f = edge_orientations(m)
        templates.append((p + rng.normal(0, 0.3, p.shape), f))
    templates.append((np.array([[-5.0, 3.0], [200.0, 9.0]]), np.array([0.1, 1.0])))  # outside: cost 1
    single = np.array([oriented_chamfer(p, f, odt, lam=0.4, tau=15) for p, f in templates])
    assert single[-1] == 1.0
    P, A, off = stack_templates(templates)
    np.testing.assert_allclose(oriented_chamfer(P, A, odt, lam=0.4, tau=15, offsets=off), single, rtol=1e-12)
    M = max(len(p) for p, _ in templates)
    padP = np.zeros((len(templates), M, 2))
    padA = np.zeros((len(templates), M))
    for b, (p, f) in enumerate(templates):
        padP[b, : len(p)], padA[b, : len(p)] = p, f
    lengths = [len(p) for p, _ in templates]
    np.testing.assert_allclose(oriented_chamfer(padP, padA, odt, lam=0.4, tau=15, lengths=lengths), single,
                               rtol=1e-12)


def test_likelihood_follows_equation_5():
    assert chamfer_likelihood(0.0, 0.5) == 1.0
    assert chamfer_likelihood(0.3, 0.5) == pytest.approx(np.exp(-0.3 / 0.5))
    costs = np.array([0.0, 0.1, 0.5])
    L = chamfer_likelihood(costs, 0.4)
    assert L.shape == (3,) and np.all(np.diff(L) < 0)
    cov = np.diag([0.1, 0.2])
    expect = np.exp(-0.3 / (2 * 0.25)) / np.sqrt(np.linalg.det(np.eye(2) + cov / 0.25))
    assert chamfer_likelihood(0.3, 0.5, cov) == pytest.approx(expect)
    with pytest.raises(ConfigError):
        chamfer_likelihood(0.1, 0.0)


def test_empty_or_bad_masks_raise_image_error():
    empty = np.zeros((32, 32), np.uint8)
    for call in (lambda: edge_orientations(empty), lambda: OrientedDistanceTransform.of(empty),
                 lambda: mask_chamfer(blob_mask(), np.zeros((128, 128)))):
        with pytest.raises(ImageError, match="empty"):
            call()
    with pytest.raises(ImageError, match="2-D"):
        OrientedDistanceTransform.of(np.ones((4, 4, 3)))


def test_bad_parameters_raise_config_error():
    m = blob_mask()
    odt = OrientedDistanceTransform.of(m)
    p, f = edge_orientations(m)
    for kw in ({"lam": 1.5}, {"tau": 0.0}, {"spread": -1}, {"offsets": [0, 5]}, {"lengths": [3]}):
        with pytest.raises(ConfigError):
            oriented_chamfer(p, f, odt, **kw)
    with pytest.raises(ConfigError):
        oriented_chamfer(p, f, odt, offsets=[0, 0, len(p)])


def reference_to_edges(points, angles, edges, edge_angles, lam=0.5, tau=20.0, spread=1, channels=8):
    """Shotton's cost from the pairwise distances, the first of tied nearest edge points taken."""
    d2 = ((np.rint(points)[:, None] - np.rint(edges)[None]) ** 2).sum(-1)
    step = orientation_channels(edge_angles, channels)[None] - orientation_channels(angles, channels)[:, None]
    step %= channels
    near = np.minimum(step, channels - step) <= spread
    d = np.sqrt(np.where(near, d2, np.inf).min(1))
    nearest = np.argmin(d2, 1)
    return float(((1 - lam) * np.minimum(d, tau) / tau
                  + lam * (2 / np.pi) * _orientation_difference(angles, edge_angles[nearest])).mean())


@pytest.mark.parametrize("seed", range(6))
def test_chamfer_to_edges_is_the_transform_lookup(seed):
    a, b = blobs(seed), blobs(seed + 100)
    pa, fa = edge_orientations(a)
    pb, fb = edge_orientations(b)
    odt = OrientedDistanceTransform.of(b)
    # The location term is the distance transforms' exactly; with orientations, ties aside.
    for spread in (None, 0, 1, 2):
        assert oriented_chamfer_to_edges(pa, fa, pb, fb, lam=0.0, spread=spread) == pytest.approx(
            oriented_chamfer(pa, fa, odt, lam=0.0, spread=spread), abs=1e-6)
    assert oriented_chamfer_to_edges(pa, fa, pb, fb) == pytest.approx(reference_to_edges(pa, fa, pb, fb), abs=1e-12)
    assert oriented_chamfer_to_edges(pa, fa, pb, fb) == pytest.approx(oriented_chamfer(pa, fa, odt), abs=0.01)
    assert oriented_chamfer_to_edges(pa, fa, pa, fa) == 0.0
    with pytest.raises(ConfigError):
        oriented_chamfer_to_edges(pa[:0], fa[:0], pb, fb)
