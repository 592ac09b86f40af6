"""Silhouette contours: segmentation of a camera image, outer contour, arc-length resampling."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .errors import ConfigError, ImageError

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

    points: np.ndarray | None  # (N, 2) float pixel coordinates, resampled, fixed orientation
    area_px: float = 0.0
    polygon: np.ndarray | None = field(default=None, repr=False)  # (M, 2) raw boundary pixels
    no_object: bool = False
    touches_border: bool = False
    too_small: bool = False
    mask: np.ndarray | None = field(default=None, repr=False)

    @property
    def usable(self) -> bool:
        """True when a contour exists and is large enough to match (border contact is allowed)."""
        return self.points is not None and not self.no_object and not self.too_small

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
        out = (image >> 8).astype(np.uint8)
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


def _distance_lut(colour: np.ndarray) -> np.ndarray:
    """|value - colour| per channel as a lookup table: far faster than array arithmetic."""
    return np.abs(np.arange(256)[:, None] - colour[None, :]).clip(0, 255).astype(np.uint8)


def background_modes(border: np.ndarray, min_contrast: float, max_modes: int = 3) -> list[np.ndarray]:
    """Background colours seen on the image border: the median when the border is one colour,
    else the k-means modes that cover at least a fifth of it (e.g. a table and the void beyond it;
    an object cut by the border covers less and stays foreground)."""
    median = np.median(border, axis=0)
    if np.mean(np.abs(border - median).max(axis=1) < min_contrast) >= 0.95:
        return [median]
    samples = border.reshape(len(border), -1).astype(np.float32)
    k = min(max_modes, len(samples))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 1.0)
    _, labels, centres = cv2.kmeans(samples, k, None, criteria, 2, cv2.KMEANS_PP_CENTERS)
    share = np.bincount(labels.ravel(), minlength=k) / len(labels)
    modes = [centres[i] for i in range(k) if share[i] >= 0.2]
    return modes or [median]


def _score_function(img: np.ndarray, params: SegmentationParams):
    """Per-pixel foreground score (uint8, higher = object) for the chosen method, fitted on `img`."""
    if params.method == "border":
        pix = img if img.ndim == 3 else img[:, :, None]
        border = np.concatenate([pix[0], pix[-1], pix[:, 0], pix[:, -1]])
        luts = [lut.reshape(1, 256, -1) if img.ndim == 3 else lut[:, 0]
                for lut in (_distance_lut(b) for b in background_modes(border, params.min_contrast))]

        def score(x: np.ndarray) -> np.ndarray:
            # Distance to the nearest background colour (the table, the void beyond it, ...).
            out = None
            for lut in luts:
                if x.ndim == 3:
                    channels = cv2.split(cv2.LUT(x, lut))
                    d = cv2.max(cv2.max(channels[0], channels[1]), channels[2])
                else:
                    d = cv2.LUT(x, lut)
                out = d if out is None else cv2.min(out, d)
            return out

        return score
    invert = params.dark_object

    def grey_score(x: np.ndarray) -> np.ndarray:
        grey = x if x.ndim == 2 else cv2.cvtColor(x, cv2.COLOR_RGB2GRAY)
        return 255 - grey if invert else grey

    return grey_score


def _threshold(score: np.ndarray, params: SegmentationParams) -> tuple[float, float]:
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
    border = np.concatenate([score[0], score[-1], score[:, 0], score[:, -1]])
    fill = max(params.min_contrast, min(edge, 4.0 * float(np.percentile(border, 99))))
    return edge, fill


FILL_MARGIN = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))


def _mask(img: np.ndarray, score_fn, thresholds: tuple[float, float], params: SegmentationParams,
          blur: bool) -> np.ndarray:
    if blur and params.blur_sigma > 0:
        # A 3x3 kernel is enough for sigma <= 1 and several times cheaper than the automatic size.
        ksize = (3, 3) if params.blur_sigma <= 1.0 else (0, 0)
        img = cv2.GaussianBlur(img, ksize, params.blur_sigma)
    score = score_fn(img)
    edge, fill = thresholds
    _, mask = cv2.threshold(score, edge, 1, cv2.THRESH_BINARY)
    if fill < edge:
        # Low-contrast parts join the object, minus a 2-pixel rim: the blurred halo around
        # bright parts would otherwise grow the outline.
        _, low = cv2.threshold(score, fill, 1, cv2.THRESH_BINARY)
        mask = cv2.bitwise_or(mask, cv2.erode(low, FILL_MARGIN))
    if params.open_radius > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * params.open_radius + 1,) * 2)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
    return mask


def segment(image: np.ndarray, params: SegmentationParams = SegmentationParams()) -> np.ndarray:
    """Binary object mask (H, W) uint8 of a uint8 grey or colour image.

    Coarse to fine: the background model, the threshold and the object's bounding box come
    from a half-size image (area averaging filters it too); the mask is then made at full
    resolution inside that box only, so the cost follows the object rather than the image.
    """
    img = validate_image(image)
    h, w = img.shape[:2]
    if min(h, w) < 128:
        score_fn = _score_function(img, params)
        blurred = cv2.GaussianBlur(img, (3, 3), params.blur_sigma) if params.blur_sigma > 0 else img
        return _mask(img, score_fn, _threshold(score_fn(blurred), params), params, blur=True)
    small = cv2.resize(img, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    score_fn = _score_function(small, params)
    threshold = _threshold(score_fn(small), params)
    coarse = _mask(small, score_fn, threshold, params, blur=False)
    rows = np.flatnonzero(coarse.any(axis=1))
    mask = np.zeros((h, w), np.uint8)
    if len(rows) == 0:
        return mask
    cols = np.flatnonzero(coarse.any(axis=0))
    pad = 4 + params.open_radius
    r0, r1 = max(2 * rows[0] - pad, 0), min(2 * rows[-1] + 2 + pad, h)
    c0, c1 = max(2 * cols[0] - pad, 0), min(2 * cols[-1] + 2 + pad, w)
    mask[r0:r1, c0:c1] = _mask(img[r0:r1, c0:c1], score_fn, threshold, params, blur=True)
    return mask


def resample_closed(points: np.ndarray, n: int = DEFAULT_SAMPLES) -> np.ndarray:
    """n points equally spaced in arc length along a closed polygon, in positive-area orientation."""
    p = np.asarray(points, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    if 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
        p = p[::-1]
    closed = np.vstack([p, p[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        raise ImageError("degenerate contour of zero length")
    t = np.arange(n) * (s[-1] / n)
    return np.column_stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])])


def outward_offset(polygon: np.ndarray, distance: float = 0.5) -> np.ndarray:
    """Move boundary-pixel centres `distance` pixels outward along the normal.

    OpenCV's contour runs through the centres of the outermost object pixels, half a pixel
    inside the true edge; without this the scale of small silhouettes is biased low.
    """
    p = np.asarray(polygon, dtype=np.float64)
    if len(p) < 3:
        return p
    tangent = np.roll(p, -2, axis=0) - np.roll(p, 2, axis=0)
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.where(norm > 0, tangent / np.maximum(norm, 1e-12), 0.0)
    sign = 1.0 if 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]) > 0 else -1.0
    return p + sign * distance * np.column_stack([tangent[:, 1], -tangent[:, 0]])


def contour_from_mask(
    mask: np.ndarray, n: int = DEFAULT_SAMPLES, min_area_px: float = 0.0, border_margin_px: int = 1
) -> ContourResult:
    """Largest outer contour of a binary mask, resampled to n points."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return ContourResult(None, no_object=True, mask=mask)
    h, w = mask.shape[:2]
    m = border_margin_px

    def on_border(c: np.ndarray) -> bool:
        c = c.reshape(-1, 2)
        return bool((c[:, 0] < m).any() or (c[:, 1] < m).any() or (c[:, 0] >= w - m).any() or (c[:, 1] >= h - m).any())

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
    touches = on_border(best)
    return ContourResult(
        resample_closed(edge, n),
        area_px=area,
        polygon=edge,
        touches_border=touches,
        too_small=area < min_area_px,
        mask=mask,
    )


def extract_contour(
    image: np.ndarray, n: int = DEFAULT_SAMPLES, params: SegmentationParams = SegmentationParams()
) -> ContourResult:
    """Filter, segment, take the object's outer contour and resample it (step A.2.1)."""
    return contour_from_mask(segment(image, params), n, params.min_area_px, params.border_margin_px)
