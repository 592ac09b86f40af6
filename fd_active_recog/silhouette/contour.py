"""Silhouette contours: segmentation of a camera image, outer contour, arc-length resampling."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import cv2
import numpy as np

from ..errors import ConfigError, ImageError

DEFAULT_SAMPLES = 512


@dataclass(frozen=True)
class SegmentationParams:
    """How the object is separated from the background.

    `border`: the background colour is the median of the image border, the object is whatever
    differs from it by more than an Otsu threshold on the colour distance (never below
    `min_contrast`); works on dark or light, grey or coloured backgrounds. `otsu`: Otsu on grey,
    object brighter than background unless `dark_object`. `fixed`: grey > `threshold`.
    """

    method: str = "border"
    blur_sigma: float = 1.0
    min_contrast: float = 20.0
    threshold: float = 127.0
    dark_object: bool = False
    open_radius: int = 1
    min_area_px: float = 400.0
    border_margin_px: int = 1

    def __post_init__(self) -> None:
        if self.method not in ("border", "otsu", "fixed"):
            raise ConfigError(f"segmentation method must be border, otsu or fixed, got {self.method!r}")
        if self.blur_sigma < 0 or self.min_area_px < 0 or self.open_radius < 0:
            raise ConfigError("segmentation blur_sigma, min_area_px and open_radius must be >= 0")


@dataclass
class ContourResult:
    """Outer contour of the object in one image, with flags instead of exceptions."""

    polygon: np.ndarray | None  # (M, 2) boundary pixels moved out to the true edge, positive area
    area_px: float = 0.0
    n_samples: int = DEFAULT_SAMPLES
    no_object: bool = False
    touches_border: bool = False
    too_small: bool = False
    mask: np.ndarray | None = field(default=None, repr=False)

    @cached_property
    def points(self) -> np.ndarray | None:
        """(N, 2) float pixel coordinates, resampled by arc length, fixed orientation."""
        # Computed on demand: recognition resamples the polygon in its own normalised frame.
        return None if self.polygon is None else resample_closed(self.polygon, self.n_samples)

    @cached_property
    def region(self) -> np.ndarray | None:
        """The segmentation's pixels inside the object's contour: the object's region alone, without
        the other blobs of the mask (the arm, the table edge, stray specks)."""
        if self.mask is None or self.polygon is None:
            return None
        inside = np.zeros(self.mask.shape[:2], np.uint8)
        cv2.fillPoly(inside, [np.round(self.polygon).astype(np.int32)], 1)
        return (self.mask != 0) & (inside != 0)

    @property
    def usable(self) -> bool:
        """True when a contour exists and is large enough to match (border contact is allowed)."""
        return self.polygon is not None and not self.no_object and not self.too_small

    def flags(self) -> dict[str, bool]:
        """The flags as a JSON-ready mapping."""
        return {"no_object": self.no_object, "touches_border": self.touches_border, "too_small": self.too_small}


def validate_image(image: np.ndarray) -> np.ndarray:
    """Check an image array (H, W), (H, W, 1), (H, W, 3) or (H, W, 4); return it as uint8."""
    if not isinstance(image, np.ndarray):
        raise ImageError(f"image must be a numpy array, got {type(image).__name__}")
    if image.size == 0 or image.ndim not in (2, 3) or min(image.shape[:2]) < 8:
        raise ImageError(f"image is empty or too small: shape {image.shape}")
    if image.ndim == 3 and image.shape[2] not in (1, 3, 4):
        raise ImageError(f"image must have 1, 3 or 4 channels, got {image.shape[2]}")
    if image.dtype == np.uint8:
        out = image
    elif image.dtype == np.uint16:
        # Scaled by the image's own bright end (99.9th percentile of a sparse sample, so one hot
        # pixel does not set it): 10- and 12-bit sensors fill only the low bits, and dropping the
        # low byte would leave them a handful of grey levels.
        peak = max(int(np.percentile(image[::4, ::4], 99.9)), 255)
        out = cv2.convertScaleAbs(image, alpha=255.0 / peak)
    elif np.issubdtype(image.dtype, np.floating):
        if not np.isfinite(image).all():
            raise ImageError("image has non-finite values")
        hi = 1.0 if image.max() <= 1.0 else 255.0
        out = np.clip(image / hi * 255.0, 0, 255).astype(np.uint8)
    else:
        raise ImageError(f"unsupported image dtype {image.dtype}")
    if out.ndim == 3 and out.shape[2] == 1:
        out = out[:, :, 0]
    if out.ndim == 3 and out.shape[2] == 4:
        out = out[:, :, :3]
    return np.ascontiguousarray(out)


def _distance_to(colour: np.ndarray):
    """|x - colour| per channel, as a function of an image: absdiff against a same-sized image of
    the colour, which OpenCV does an order of magnitude faster than against a scalar."""
    value = np.clip(np.rint(colour), 0, 255).astype(np.uint8)

    def distance(x: np.ndarray) -> np.ndarray:
        ref = np.empty(x.shape, np.uint8)
        # Row by row: numpy broadcasts a whole row per copy, but a 3-vector only per pixel.
        ref[:] = np.tile(value, x.shape[1]).reshape(x.shape[1:]) if x.ndim == 3 else value[0]
        return cv2.absdiff(x, ref)

    return distance


def channel_median(samples: np.ndarray) -> np.ndarray:
    """Per-channel median of (L, C) uint8 samples, from histograms (np.median sorts, ~20x slower)."""
    x = samples.reshape(len(samples), -1)
    n = len(x)
    out = np.empty(x.shape[1])
    for c in range(x.shape[1]):
        cdf = np.cumsum(np.bincount(x[:, c], minlength=256))
        lo, hi = np.searchsorted(cdf, [(n - 1) // 2, n // 2], side="right")
        out[c] = 0.5 * (lo + hi)
    return out


def background_modes(border: np.ndarray, min_contrast: float, max_modes: int = 3) -> list[np.ndarray]:
    """Background colours seen on the image border: the median when the border is one colour,
    else the k-means modes that cover at least a fifth of it (e.g. a table and the void beyond it;
    an object cut by the border covers less and stays foreground)."""
    border = border.reshape(len(border), -1)
    median = channel_median(border) if border.dtype == np.uint8 else np.median(border, axis=0)
    # Twice the distance in int16: exact for half-integer medians, and far cheaper than floats.
    twice = np.abs(border.astype(np.int16) * 2 - np.rint(2 * median).astype(np.int16))
    spread = np.maximum.reduce(list(twice.T))  # per-column maxima: a reduction along axis 1 is slow
    if np.count_nonzero(spread < 2 * min_contrast) >= 0.95 * len(border):
        return [median]
    samples = border.astype(np.float32)
    k = min(max_modes, len(samples))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 1.0)
    _, labels, centres = cv2.kmeans(samples, k, None, criteria, 2, cv2.KMEANS_PP_CENTERS)
    share = np.bincount(labels.ravel(), minlength=k) / len(labels)
    modes = [centres[i] for i in range(k) if share[i] >= 0.2]
    return modes or [median]


def _score_function(border: np.ndarray, params: SegmentationParams):
    """Per-pixel foreground score (uint8, higher = object) for the chosen method, fitted on the
    image border `border` (L[, C])."""
    if params.method == "border":
        distances = [_distance_to(np.atleast_1d(b)) for b in background_modes(border, params.min_contrast)]

        def score(x: np.ndarray) -> np.ndarray:
            # Distance to the nearest background colour (the table, the void beyond it, ...).
            out = None
            for distance in distances:
                d = distance(x)
                if d.ndim == 3:
                    # Strided channel views: cheaper than cv2.split's three copies.
                    d = np.maximum(np.maximum(d[..., 0], d[..., 1]), d[..., 2])
                out = d if out is None else np.minimum(out, d)
            return out

        return score
    invert = params.dark_object

    def grey_score(x: np.ndarray) -> np.ndarray:
        grey = x if x.ndim == 2 else cv2.cvtColor(x, cv2.COLOR_RGB2GRAY)
        return 255 - grey if invert else grey

    return grey_score


def _border(img: np.ndarray) -> np.ndarray:
    """The outermost rows and columns of an image as one (1, L[, C]) strip."""
    strip = np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]])
    return strip[None]


def _threshold(score: np.ndarray, border_score: np.ndarray, params: SegmentationParams) -> tuple[float, float]:
    """(edge, fill) thresholds. The edge threshold (Otsu, never below min_contrast) puts the
    outline at about half the contrast. The fill threshold is lower, bounded by the background's
    own spread on the border, so that the shaded side of an object still counts as object."""
    if params.method == "fixed":
        t = 255.0 - params.threshold if params.dark_object else params.threshold
        return t, t
    otsu, _ = cv2.threshold(score, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    if params.method != "border":
        return otsu, otsu
    edge = max(params.min_contrast, otsu)
    b = border_score.ravel()
    k = int(0.99 * (len(b) - 1))
    fill = max(params.min_contrast, min(edge, 4.0 * float(np.partition(b, k)[k])))  # 99th percentile
    return edge, fill


FILL_MARGIN = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))


def _mask(score: np.ndarray, thresholds: tuple[float, float], params: SegmentationParams) -> np.ndarray:
    edge, fill = thresholds
    _, mask = cv2.threshold(score, edge, 1, cv2.THRESH_BINARY)
    if fill < edge:
        # Low-contrast parts join the object, minus a 2-pixel rim: the blurred halo around
        # bright parts would otherwise grow the outline.
        _, low = cv2.threshold(score, fill, 1, cv2.THRESH_BINARY)
        mask = cv2.bitwise_or(mask, cv2.erode(low, FILL_MARGIN))
    if params.open_radius > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _disc(params.open_radius))
    return mask


@lru_cache(maxsize=8)
def _disc(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1,) * 2)


def _blur(img: np.ndarray, params: SegmentationParams) -> np.ndarray:
    if params.blur_sigma <= 0:
        return img
    # A 3x3 kernel is enough for sigma <= 1 and several times cheaper than the automatic size.
    ksize = (3, 3) if params.blur_sigma <= 1.0 else (0, 0)
    return cv2.GaussianBlur(img, ksize, params.blur_sigma)


def segment_roi(image: np.ndarray, params: SegmentationParams = SegmentationParams()) -> tuple[np.ndarray, tuple]:
    """Binary object mask (H, W) uint8 and the box (r0, r1, c0, c1) outside which it is empty.

    Coarse to fine: a quarter-size image of 2x2 block averages (filtered about as much as the
    blur filters the full one) gives the background model and the fill threshold from its
    border, Otsu's threshold and the object's bounding box; the mask is then made at full
    resolution inside that box only, so the cost follows the object rather than the image. A
    mask that reaches the box's edge inside the image (a thin part the coarse pass missed) grows
    the box and is made again.
    """
    img = validate_image(image)
    h, w = img.shape[:2]
    if min(h, w) < 256:
        score_fn = _score_function(_border(img)[0], params)
        score = score_fn(_blur(img, params))
        return _mask(score, _threshold(score, _border(score), params), params), (0, h, 0, w)
    # Linear interpolation at a quarter averages 2x2 blocks (rows 4i+1, 4i+2): as filtered as a
    # half-size image, at half the memory traffic of an area average over the whole image.
    quarter = cv2.resize(img, (w // 4, h // 4), interpolation=cv2.INTER_LINEAR)
    quarter_border = _border(quarter)
    score_fn = _score_function(quarter_border[0], params)
    quarter_score = score_fn(quarter)
    threshold = _threshold(quarter_score, score_fn(quarter_border), params)
    # The box only bounds the fine pass: a plain low threshold errs on the large side, which
    # costs time but never clips a thin part the opening would have removed.
    _, coarse = cv2.threshold(quarter_score, min(threshold), 1, cv2.THRESH_BINARY)
    x, y, bw, bh = cv2.boundingRect(coarse)
    mask = np.zeros((h, w), np.uint8)
    if bw == 0 or bh == 0:
        return mask, (0, 0, 0, 0)
    pad = 6 + params.open_radius
    r0, r1 = max(4 * y - pad, 0), min(4 * (y + bh) + pad, h)
    c0, c1 = max(4 * x - pad, 0), min(4 * (x + bw) + pad, w)
    while True:
        roi = _mask(_blur(score_fn(img[r0:r1, c0:c1]), params), threshold, params)
        # Sides where the mask reaches a box edge that is not the image's edge.
        grow = [r0 > 0 and roi[0].any(), r1 < h and roi[-1].any(), c0 > 0 and roi[:, 0].any(),
                c1 < w and roi[:, -1].any()]
        if not any(grow):
            break
        step = 8 * pad
        r0, r1 = (max(r0 - step, 0) if grow[0] else r0), (min(r1 + step, h) if grow[1] else r1)
        c0, c1 = (max(c0 - step, 0) if grow[2] else c0), (min(c1 + step, w) if grow[3] else c1)
    mask[r0:r1, c0:c1] = roi
    return mask, (int(r0), int(r1), int(c0), int(c1))


def segment(image: np.ndarray, params: SegmentationParams = SegmentationParams()) -> np.ndarray:
    """Binary object mask (H, W) uint8 of a uint8 grey or colour image."""
    return segment_roi(image, params)[0]


def _signed_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1])


def resample_closed(points: np.ndarray, n: int = DEFAULT_SAMPLES) -> np.ndarray:
    """n points equally spaced in arc length along a closed polygon, in positive-area orientation."""
    p = np.asarray(points, dtype=np.float64)
    if _signed_area(p) < 0:
        p = p[::-1]
    closed = np.concatenate([p, p[:1]])
    step = np.diff(closed, axis=0)
    s = np.empty(len(closed))
    s[0] = 0.0
    np.cumsum(np.sqrt(step[:, 0] ** 2 + step[:, 1] ** 2), out=s[1:])  # hypot is several times slower
    if s[-1] <= 0:
        raise ImageError("degenerate contour of zero length")
    t = np.arange(n) * (s[-1] / n)
    out = np.empty((n, 2))
    out[:, 0] = np.interp(t, s, closed[:, 0])
    out[:, 1] = np.interp(t, s, closed[:, 1])
    return out


def outward_offset(polygon: np.ndarray, distance: float = 0.5) -> np.ndarray:
    """Move boundary-pixel centres `distance` pixels outward along the normal.

    OpenCV's contour runs through the centres of the outermost object pixels, half a pixel
    inside the true edge; without this the scale of small silhouettes is biased low.
    """
    p = np.asarray(polygon, dtype=np.float64)
    if len(p) < 3:
        return p
    # Central difference over two samples either side, on the closed curve.
    wrapped = np.concatenate([p[-2:], p, p[:2]])
    tangent = wrapped[4:] - wrapped[:-4]
    norm = np.sqrt(tangent[:, 0] ** 2 + tangent[:, 1] ** 2)
    scale = np.where(norm > 0, distance / np.maximum(norm, 1e-12), 0.0)
    if _signed_area(p) <= 0:
        scale = -scale
    out = p.copy()
    out[:, 0] += scale * tangent[:, 1]
    out[:, 1] -= scale * tangent[:, 0]
    return out


def contour_from_mask(
    mask: np.ndarray, n: int = DEFAULT_SAMPLES, min_area_px: float = 0.0, border_margin_px: int = 1,
    roi: tuple | None = None,
) -> ContourResult:
    """Largest outer contour of a binary mask, resampled to n points; `roi` (r0, r1, c0, c1) is a
    box known to hold all of the mask, searched alone."""
    mask = mask.astype(np.uint8, copy=False)
    r0, r1, c0, c1 = roi if roi is not None else (0, mask.shape[0], 0, mask.shape[1])
    if r1 <= r0 or c1 <= c0:
        return ContourResult(None, no_object=True, mask=mask)
    contours, _ = cv2.findContours(np.ascontiguousarray(mask[r0:r1, c0:c1]), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE, offset=(int(c0), int(r0)))
    if not contours:
        return ContourResult(None, no_object=True, mask=mask)
    h, w = mask.shape[:2]
    m = border_margin_px

    def on_border(c: np.ndarray) -> bool:
        x, y, bw, bh = cv2.boundingRect(c)
        return x < m or y < m or x + bw > w - m or y + bh > h - m

    areas = np.array([cv2.contourArea(c) for c in contours])
    # The object is the largest region clear of the border when there is one big enough: regions
    # cut by the border are more often the arm, the table edge or the void beyond it.
    inside = np.array([not on_border(c) for c in contours]) & (areas >= max(min_area_px, 1.0))
    pick = int(np.argmax(np.where(inside, areas, -1))) if inside.any() else int(np.argmax(areas))
    best = contours[pick].reshape(-1, 2)
    area = float(areas[pick])
    edge = outward_offset(best)
    if len(best) < 3 or area <= 0:
        return ContourResult(None, area_px=area, no_object=True, mask=mask)
    touches = on_border(contours[pick])
    if _signed_area(edge) < 0:
        edge = edge[::-1]
    return ContourResult(
        edge,
        area_px=area,
        n_samples=n,
        touches_border=touches,
        too_small=area < min_area_px,
        mask=mask,
    )


def extract_contour(
    image: np.ndarray, n: int = DEFAULT_SAMPLES, params: SegmentationParams = SegmentationParams()
) -> ContourResult:
    """Filter, segment, take the object's outer contour and resample it (step A.2.1)."""
    mask, roi = segment_roi(image, params)
    return contour_from_mask(mask, n, params.min_area_px, params.border_margin_px, roi)


def half_contrast_region(image: np.ndarray, contour: ContourResult,
                         params: SegmentationParams = SegmentationParams()) -> np.ndarray | None:
    """The object's region with its outline at half the object's contrast: the region's interior, and
    the pixels near its edge (two inside, one outside) whose unblurred score lies above halfway
    between the region's median score and the background's just outside it.

    The segmentation's mask is made for finding the object: its blur and an edge threshold that
    Otsu puts low on a two-level image widen it by about a pixel all round. A cue that compares
    the silhouette's shape pixel by pixel with renders (method C) needs the edge where the
    image's contrast is halved, as a rendered silhouette's area-averaged edge is.
    """
    region = contour.region
    if region is None or not region.any():
        return None
    img = validate_image(image)
    score = _score_function(_border(img)[0], params)(img)
    r = region.astype(np.uint8)
    # Halfway between the object's level and the background's just outside it (the border method
    # scores the background near 0, the grey methods at its grey level).
    ring = (cv2.dilate(r, _disc(3)) != 0) & (cv2.dilate(r, _disc(1)) == 0)
    background = float(np.median(score[ring])) if ring.any() else 0.0
    level = float(np.median(score[region]))
    half = 0.5 * (level + background)
    # Only a band of two pixels inside and one outside the region's edge is decided again (the
    # blur and the low edge threshold widen it by one or two): a shaded patch inside stays object.
    inner = cv2.erode(r, _disc(2)) != 0
    band = (cv2.dilate(r, np.ones((3, 3), np.uint8)) != 0) & ~inner
    mask = inner | (band & (score > half))
    return mask if mask.any() else region
