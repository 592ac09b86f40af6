"""Segmentation, outer contour and its flags, resampling, image validation."""

import cv2
import numpy as np
import pytest

from fd_active_recog.errors import ConfigError, ImageError
from fd_active_recog.silhouette.contour import (
    SegmentationParams,
    contour_from_mask,
    extract_contour,
    resample_closed,
    segment,
    segment_roi,
    validate_image,
)


def disc_image(centre=(320, 240), radius=80, bg=(30, 30, 40), fg=(200, 150, 90), noise=3.0, seed=0):
    img = np.full((480, 640, 3), bg, np.uint8)
    cv2.circle(img, centre, radius, fg, -1)
    rng = np.random.default_rng(seed)
    return np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)


def test_disc_contour_is_circular_and_resampled():
    c = extract_contour(disc_image())
    assert c.usable and not c.touches_border
    r = np.linalg.norm(c.points - c.points.mean(axis=0), axis=1)
    assert np.abs(r - 80).max() < 1.5
    steps = np.linalg.norm(np.diff(np.vstack([c.points, c.points[:1]]), axis=0), axis=1)
    assert steps.std() / steps.mean() < 0.05
    assert len(c.points) == 512


def test_light_background_and_dark_object():
    c = extract_contour(disc_image(bg=(230, 230, 230), fg=(40, 60, 50)))
    assert c.usable
    assert c.area_px == pytest.approx(np.pi * 80**2, rel=0.03)


def test_no_object_is_a_flag_not_an_exception():
    flat = np.full((480, 640, 3), 90, np.uint8) + np.random.default_rng(0).normal(0, 3, (480, 640, 3)).astype(np.uint8)
    c = extract_contour(flat)
    assert c.no_object and not c.usable and c.points is None


def test_border_contact_and_too_small_are_flagged():
    c = extract_contour(disc_image(centre=(20, 240)))
    assert c.touches_border and c.usable
    small = extract_contour(disc_image(radius=6))
    assert small.too_small and not small.usable


def test_orientation_is_fixed_whatever_the_input_direction():
    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    ccw = np.column_stack([np.cos(t), np.sin(t)])
    a = resample_closed(ccw, 64)
    b = resample_closed(ccw[::-1], 64)
    area = lambda p: 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])  # noqa: E731
    assert area(a) > 0 and area(b) > 0


def test_largest_component_is_taken():
    mask = np.zeros((200, 200), np.uint8)
    cv2.rectangle(mask, (10, 10), (30, 30), 1, -1)
    cv2.circle(mask, (120, 120), 50, 1, -1)
    c = contour_from_mask(mask)
    assert abs(c.points.mean(axis=0) - [120, 120]).max() < 1


@pytest.mark.parametrize(
    "bad",
    [np.zeros((0, 0), np.uint8), np.zeros((480, 640, 2), np.uint8), np.zeros((4, 4), np.uint8), "not an array"],
)
def test_bad_images_raise_image_error(bad):
    with pytest.raises(ImageError):
        validate_image(bad)


def test_other_dtypes_are_converted():
    assert validate_image(np.zeros((20, 20), np.uint16)).dtype == np.uint8
    assert validate_image(np.ones((20, 20, 1), np.float32)).shape == (20, 20)
    with pytest.raises(ImageError):
        validate_image(np.full((20, 20), np.nan))


def test_twelve_bit_data_in_sixteen_bit_images_is_segmented():
    """A 12-bit sensor fills 0..4095: dropping the low byte would leave 16 grey levels."""
    img = np.full((120, 160, 3), 400, np.uint16)
    img[30:90, 50:110] = 3000
    c = extract_contour(img)
    assert c.usable and c.area_px == pytest.approx(60 * 60, rel=0.05)


def test_segmentation_methods():
    img = disc_image()
    for method in ("border", "otsu", "fixed"):
        m = segment(img, SegmentationParams(method=method, threshold=100))
        assert m.sum() == pytest.approx(np.pi * 80**2, rel=0.05)
    with pytest.raises(ConfigError):
        SegmentationParams(method="magic")


def test_table_and_void_beyond_it_are_both_background():
    img = np.full((480, 640, 3), (90, 92, 100), np.uint8)  # table
    img[:150] = (250, 250, 250)  # the void beyond the table edge
    cv2.rectangle(img, (560, 300), (640, 480), (200, 120, 40), -1)  # an arm part cut by the border
    cv2.circle(img, (320, 300), 70, (210, 180, 120), -1)
    img = np.clip(img + np.random.default_rng(0).normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    c = extract_contour(img)
    assert c.usable and not c.touches_border
    assert np.abs(c.points.mean(axis=0) - [320, 300]).max() < 2
    assert c.area_px == pytest.approx(np.pi * 70**2, rel=0.05)


def test_thin_part_missed_by_the_coarse_pass_is_kept():
    # The coarse pass averages rows 4i+1 and 4i+2. A faint 3-pixel bar on rows 243-245 shows there
    # only in rows 245/246, at half its contrast of 36: below the threshold of 20, so the coarse
    # box ends at the disc. At full resolution the bar is object and reaches 60 pixels past the
    # disc: the box must grow to take it in.
    img = np.full((480, 640, 3), (30, 30, 40), np.uint8)
    cv2.circle(img, (320, 240), 60, (66, 66, 76), -1)
    img[243:246, 370:443] = (66, 66, 76)  # two columns more: blur and opening round the tip
    mask, (r0, r1, c0, c1) = segment_roi(img)
    assert mask[243:246, 370:441].all()
    assert c1 >= 441
    c = extract_contour(img)
    assert c.polygon[:, 0].max() > 439
