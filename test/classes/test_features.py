"""Rectangle-pair features and silhouette alignment (method C, paper 002 section 3.1)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fd_active_recog.classes.features import RectanglePairs, align_silhouette, features, integral_images
from fd_active_recog.errors import ConfigError, ImageError


def brute_features(images: np.ndarray, pairs: RectanglePairs) -> np.ndarray:
    out = np.empty((len(images), len(pairs)))
    for d, ((a0, b0, a1, b1), (c0, e0, c1, e1)) in enumerate(pairs.rects):
        out[:, d] = images[:, a0:a1, b0:b1].mean(axis=(1, 2)) - images[:, c0:c1, e0:e1].mean(axis=(1, 2))
    return out


def test_integral_images_shape_and_values(rng):
    imgs = rng.random((3, 7, 5))
    II = integral_images(imgs)
    assert II.shape == (3, 8, 6)
    assert (II[:, 0] == 0).all() and (II[:, :, 0] == 0).all()
    np.testing.assert_allclose(II[:, 1:, 1:], imgs.cumsum(axis=1).cumsum(axis=2), rtol=0, atol=1e-12)
    assert integral_images(imgs[0]).shape == (1, 8, 6)
    assert integral_images(imgs > 0.5, dtype=np.float32).dtype == np.float32


def test_feature_of_a_constant_image_is_zero(rng):
    pairs = RectanglePairs.random(500, 32, rng)
    for c in (0.0, 1.0, 0.37):
        F = features(integral_images(np.full((2, 32, 32), c)), pairs)
        assert F.shape == (2, 500)
        assert np.abs(F).max() < 1e-6


def test_hand_computed_rectangles():
    img = np.arange(20, dtype=np.float64).reshape(4, 5)  # img[y, x] = 5 y + x
    rects = np.array([
        [[0, 0, 2, 2], [1, 1, 4, 5]],  # mean(0, 1, 5, 6) = 3;  rows 1-3, cols 1-4: mean = 5*2 + 2.5 = 12.5
        [[3, 4, 4, 5], [0, 0, 1, 1]],  # the last pixel (19) minus the first (0)
        [[0, 0, 4, 5], [2, 0, 3, 5]],  # whole image (9.5) minus row 2 (12)
    ])
    pairs = RectanglePairs(rects, (4, 5))
    F = features(integral_images(img), pairs)
    np.testing.assert_allclose(F[0], [3.0 - 12.5, 19.0, 9.5 - 12.0], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(pairs.areas(), [[4, 12], [1, 1], [20, 5]])


def test_features_match_brute_force_in_any_chunking(rng):
    imgs = rng.random((6, 20, 24))
    pairs = RectanglePairs.random(300, (20, 24), rng)
    ref = brute_features(imgs, pairs)
    II = integral_images(imgs)
    for chunk in (1, 100, 1 << 22):
        F = features(II, pairs, dtype=np.float64, chunk_elements=chunk)
        np.testing.assert_allclose(F, ref, rtol=0, atol=1e-12)
    # an integral image in ordinary (sample-major) memory gives the same
    np.testing.assert_allclose(features(np.ascontiguousarray(II), pairs), ref, rtol=0, atol=1e-5)


def test_random_pairs_fit_the_image_and_follow_the_seed():
    a = RectanglePairs.random(1000, (30, 40), np.random.default_rng(5), min_side=2, max_side=10)
    b = RectanglePairs.random(1000, (30, 40), np.random.default_rng(5), min_side=2, max_side=10)
    np.testing.assert_array_equal(a.rects, b.rects)
    assert a.rects.shape == (1000, 2, 4) and len(a) == 1000 and a.size == (30, 40)
    y0, x0, y1, x1 = np.moveaxis(a.rects, -1, 0)
    assert (y0 >= 0).all() and (x0 >= 0).all() and (y1 <= 30).all() and (x1 <= 40).all()
    assert ((y1 - y0) >= 2).all() and ((y1 - y0) <= 10).all() and ((x1 - x0) <= 10).all()
    assert len(np.unique(y0)) > 15 and len(np.unique(x1 - x0)) == 9


def test_bad_pairs_and_images_are_refused(rng):
    with pytest.raises(ConfigError):
        RectanglePairs(np.array([[[0, 0, 5, 5], [0, 0, 0, 3]]]), (8, 8))  # empty rectangle
    with pytest.raises(ConfigError):
        RectanglePairs(np.array([[[0, 0, 9, 5], [0, 0, 1, 1]]]), (8, 8))  # outside
    with pytest.raises(ImageError):
        features(integral_images(np.zeros((2, 8, 9))), RectanglePairs.random(3, 8, rng))
    with pytest.raises(ImageError):
        align_silhouette(np.zeros((10, 10), bool), 32)


def polygon_mask(shape: tuple[int, int], offset: tuple[float, float], scale: float) -> np.ndarray:
    """A lopsided 'person-like' polygon, drawn at sub-pixel precision."""
    pts = np.array([[0, 0], [30, 4], [42, 40], [26, 70], [34, 100], [12, 100], [8, 60], [-6, 30]], float)
    pts = pts * scale + np.asarray(offset)
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.round(pts * 16).astype(np.int32)], 255, lineType=cv2.LINE_8, shift=4)
    return mask


def iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a >= 0.5, b >= 0.5
    return float((a & b).sum() / (a | b).sum())


def test_align_silhouette_is_invariant_to_translation_and_scale():
    ref = align_silhouette(polygon_mask((240, 200), (40, 30), 1.5), 64)
    assert ref.shape == (64, 64) and ref.dtype == np.float32
    assert 0.0 <= ref.min() and ref.max() <= 1.0
    for shape, offset, scale in [((240, 200), (120, 70), 1.5),  # moved
                                 ((500, 400), (60, 50), 4.0),  # larger
                                 ((160, 120), (10, 5), 1.0),  # smaller
                                 ((700, 300), (150, 400), 2.5)]:
        out = align_silhouette(polygon_mask(shape, offset, scale), 64)
        assert iou(ref, out) >= 0.95, (shape, offset, scale, iou(ref, out))
    # bool, 0/1 uint8 and float masks of one silhouette align the same
    m = polygon_mask((240, 200), (40, 30), 1.5)
    np.testing.assert_array_equal(align_silhouette(m > 0, 64), ref)
    np.testing.assert_array_equal(align_silhouette((m > 0).astype(np.float64), 64), ref)


def test_align_silhouette_fills_the_longer_side_and_centres():
    mask = np.zeros((100, 100), bool)
    mask[10:90, 40:60] = True  # 80 tall, 20 wide
    out = align_silhouette(mask, 32)
    rows = np.flatnonzero(out.max(axis=1) > 0.5)
    cols = np.flatnonzero(out.max(axis=0) > 0.5)
    assert rows[0] == 0 and rows[-1] == 31  # the longer side fills the frame
    assert cols[0] == 12 and cols[-1] == 19  # 8 columns, centred: (32 - 8) // 2 = 12
    wide = align_silhouette(mask.T, 32)
    np.testing.assert_array_equal(wide, out.T)
