"""Rectangle-pair features of aligned silhouettes (method C, paper 002 section 3.1).

A silhouette is first *aligned*: cropped to its bounding box, scaled so that its longer side
fills a `size` x `size` frame and centred in it (`align_silhouette`). Then `D` random pairs of
axis-aligned rectangles (`RectanglePairs.random`) turn it into a D-vector: feature d is the mean
intensity inside rectangle 1 of pair d minus the mean inside rectangle 2,

    f_d(I) = mean_{R_d,1}(I) - mean_{R_d,2}(I),

read from the integral image in four look-ups per rectangle (`integral_images`, `features`).

Rectangles are half-open pixel boxes (y0, x0, y1, x1): rows y0..y1-1, columns x0..x1-1, so the
sum over one is  II[y1, x1] - II[y0, x1] - II[y1, x0] + II[y0, x0]  with the integral image
II[y, x] = sum of the pixels above and left of (y, x), of shape (H+1, W+1).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ConfigError, ImageError

# The most values one gather of `features` may hold (32 MiB of float64).
_CHUNK_ELEMENTS = 1 << 22


def _size_hw(size: int | tuple[int, int]) -> tuple[int, int]:
    """(H, W) of an int or a pair, each a whole number >= 1."""
    hw = (size, size) if np.isscalar(size) else tuple(size)
    if len(hw) != 2 or any(isinstance(v, bool) or int(v) != v or int(v) < 1 for v in hw):
        raise ConfigError(f"image size must be a positive whole number or a pair of them, got {size!r}")
    return int(hw[0]), int(hw[1])


@dataclass(frozen=True)
class RectanglePairs:
    """D pairs of half-open rectangles (y0, x0, y1, x1) inside an H x W image (paper 002, section 3.1)."""

    rects: np.ndarray  # (D, 2, 4) int: pair d, rectangle 1 or 2, (y0, x0, y1, x1)
    size: tuple[int, int]  # (H, W) of the images the pairs are drawn for

    def __post_init__(self) -> None:
        rects = np.asarray(self.rects)
        if rects.ndim != 3 or rects.shape[1:] != (2, 4) or not np.issubdtype(rects.dtype, np.integer):
            raise ConfigError(f"rectangle pairs must be a (D, 2, 4) integer array, got {rects.dtype} {rects.shape}")
        H, W = _size_hw(self.size)
        y0, x0, y1, x1 = np.moveaxis(rects, -1, 0)
        if rects.size and (
            (y0 < 0).any() or (x0 < 0).any() or (y1 > H).any() or (x1 > W).any() or (y1 <= y0).any() or (x1 <= x0).any()
        ):
            raise ConfigError(f"every rectangle must be non-empty and inside the {H}x{W} image")
        object.__setattr__(self, "rects", rects.astype(np.int32))
        object.__setattr__(self, "size", (H, W))

    def __len__(self) -> int:
        return len(self.rects)

    @classmethod
    def random(
        cls,
        D: int,
        size: int | tuple[int, int],
        rng: np.random.Generator,
        min_side: int = 1,
        max_side: int | None = None,
    ) -> RectanglePairs:
        """Draw D pairs: each rectangle's height and width uniform in [min_side, max_side], then its
        position uniform among the places where it fits (paper 002: arbitrary centroids and sizes)."""
        H, W = _size_hw(size)
        if isinstance(D, bool) or int(D) != D or D < 0:
            raise ConfigError(f"the number of rectangle pairs must be a whole number >= 0, got {D!r}")
        hi_h = H if max_side is None else min(int(max_side), H)
        hi_w = W if max_side is None else min(int(max_side), W)
        if min_side < 1 or min_side > min(hi_h, hi_w):
            raise ConfigError(f"rectangle sides must allow [{min_side}, {max_side}] inside {H}x{W}")
        shape = (int(D), 2)
        h = rng.integers(min_side, hi_h + 1, size=shape)
        w = rng.integers(min_side, hi_w + 1, size=shape)
        y0 = rng.integers(0, H - h + 1)
        x0 = rng.integers(0, W - w + 1)
        return cls(np.stack([y0, x0, y0 + h, x0 + w], axis=-1).astype(np.int32), (H, W))

    def areas(self) -> np.ndarray:
        """(D, 2) pixel count of every rectangle."""
        r = self.rects.astype(np.int64)
        return (r[..., 2] - r[..., 0]) * (r[..., 3] - r[..., 1])


def integral_images(masks: np.ndarray, dtype: type = np.float64) -> np.ndarray:
    """(n, H+1, W+1) integral images II[y, x] = sum of masks[:, :y, :x] of (n, H, W) or (H, W) images.

    The result is stored pixel-major (a view whose samples are the fastest axis), the layout that
    `features` reads without a copy; float32 halves memory and time and is exact for binary
    masks up to 2**24 pixels.
    """
    m = np.asarray(masks)
    if m.ndim == 2:
        m = m[None]
    if m.ndim != 3:
        raise ImageError(f"images must be (H, W) or (n, H, W), got shape {m.shape}")
    n, H, W = m.shape
    out = np.zeros((H + 1, W + 1, n), dtype=dtype)
    step = 128  # samples per block: the block's cumulative sums stay in cache
    for s in range(0, n, step):
        block = np.ascontiguousarray(m[s : s + step].astype(dtype, copy=False).reshape(-1, H * W).T).reshape(H, W, -1)
        for y in range(1, H):  # one image row / column at a time, all samples of the block at once
            block[y] += block[y - 1]
        for x in range(1, W):
            block[:, x] += block[:, x - 1]
        out[1:, 1:, s : s + step] = block
    return np.moveaxis(out, -1, 0)


def features(
    integral: np.ndarray,
    pairs: RectanglePairs,
    dtype: type = np.float32,
    chunk_elements: int = _CHUNK_ELEMENTS,
) -> np.ndarray:
    """(n, D) rectangle-pair features f_d = mean(R_d,1) - mean(R_d,2) from (n, H+1, W+1) integral images.

    Vectorised over samples and pairs: the 8 corner values of a chunk of pairs are gathered for
    all samples at once (at most about `chunk_elements` values per gather) and combined with the
    weights +-1/area. The result is column-major (each feature contiguous, what the forest's
    binning reads); the integral images of `integral_images` are read without a copy.
    """
    II = np.asarray(integral)
    if II.ndim == 2:
        II = II[None]
    H, W = pairs.size
    if II.ndim != 3 or II.shape[1:] != (H + 1, W + 1):
        raise ImageError(f"integral images must be (n, {H + 1}, {W + 1}) for {H}x{W} pairs, got {II.shape}")
    n = II.shape[0]
    pixel_major = np.moveaxis(II, 0, -1)
    flat = (pixel_major if pixel_major.flags.c_contiguous else np.ascontiguousarray(pixel_major)).reshape(-1, n)
    r = pairs.rects.astype(np.int64)
    y0, x0, y1, x1 = r[..., 0], r[..., 1], r[..., 2], r[..., 3]
    stride = W + 1
    # Corner look-ups of every pair, (D, 8): rectangle 1's four corners, then rectangle 2's.
    corners = np.stack([y1 * stride + x1, y0 * stride + x1, y1 * stride + x0, y0 * stride + x0], axis=-1)
    corners = corners.reshape(-1, 8)
    # Their weights: +-1 / area for rectangle 1, the opposite for rectangle 2.
    weights = (np.array([1.0, -1.0, -1.0, 1.0]) / pairs.areas()[..., None]) * np.array([1.0, -1.0])[:, None]
    weights = weights.reshape(-1, 8).astype(flat.dtype if np.issubdtype(flat.dtype, np.floating) else np.float64)
    D = len(pairs)
    out = np.empty((D, n), dtype=dtype)
    step = max(1, int(chunk_elements) // max(1, 8 * n))
    for s in range(0, D, step):
        vals = flat[corners[s : s + step].reshape(-1)].reshape(-1, 8, n)
        out[s : s + step] = np.einsum("dkn,dk->dn", vals, weights[s : s + step])
    return out.T


def align_silhouette(mask: np.ndarray, size: int) -> np.ndarray:
    """Crop a silhouette to its bounding box, scale its longer side to `size` (aspect kept, cv2 INTER_AREA)
    and centre it in a `size` x `size` float32 image in [0, 1].

    The silhouette is the nonzero pixels of a bool or integer mask (taken as 0/1), or of a float
    mask in [0, 1] (values kept, clipped). Centring choice: the centre of the bounding box goes to
    the centre of the frame (offsets rounded down), so the whole silhouette always fits and the
    result depends on the shape only, not on where or how large it was in the input; the shorter
    side is padded with zeros on both sides.
    """
    m = np.asarray(mask)
    if m.ndim != 2 or m.size == 0:
        raise ImageError(f"a silhouette mask must be a non-empty 2-D array, got shape {m.shape}")
    size_h, _ = _size_hw(size)
    img = (
        np.clip(m.astype(np.float32), 0.0, 1.0) if np.issubdtype(m.dtype, np.floating) else (m != 0).astype(np.float32)
    )
    rows = np.flatnonzero(img.any(axis=1))
    cols = np.flatnonzero(img.any(axis=0))
    if rows.size == 0:
        raise ImageError("the silhouette mask is empty (no foreground pixel)")
    crop = img[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    h, w = crop.shape
    scale = size_h / max(h, w)
    nh = min(size_h, max(1, int(round(h * scale))))
    nw = min(size_h, max(1, int(round(w * scale))))
    resized = cv2.resize(crop, (nw, nh), interpolation=cv2.INTER_AREA)
    out = np.zeros((size_h, size_h), dtype=np.float32)
    top, left = (size_h - nh) // 2, (size_h - nw) // 2
    out[top : top + nh, left : left + nw] = np.clip(resized, 0.0, 1.0)
    return out
