"""Image files as arrays: what `recognize` reads."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import ImageError
from ..silhouette.contour import validate_image


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file (any OpenCV format, 8 or 16 bit) as an RGB or grey uint8 array."""
    p = Path(path)
    if not p.is_file():
        raise ImageError(f"image not found: {p}")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ImageError(f"cannot decode image {p} (not an image file, or corrupt)")
    if img.ndim == 3 and img.shape[2] >= 3:
        img = cv2.cvtColor(img[:, :, :3], cv2.COLOR_BGR2RGB)
    return validate_image(img)


def depth_in_metres(depth: np.ndarray, millimetres: bool = False) -> np.ndarray:
    """float32 metres with NaN for no return (NaN, inf, 0 or negative), from metres or millimetres."""
    d = depth.astype(np.float32) / (1000.0 if millimetres else 1.0)
    d[~(np.isfinite(d) & (d > 0))] = np.nan
    return d


def read_depth(path: str | Path) -> np.ndarray:
    """A depth image as float32 metres with NaN for no return: `.npy` float metres (NaN or 0 for
    no return) or a 16-bit PNG in millimetres (0 for no return)."""
    p = Path(path)
    if not p.is_file():
        raise ImageError(f"depth image not found: {p}")
    if p.suffix.lower() == ".npy":
        try:
            d = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ImageError(f"cannot read depth {p}: {exc}") from None
        if d.ndim != 2 or d.dtype.kind != "f" or d.size == 0:
            raise ImageError(f"depth {p} must be a non-empty 2-D float array in metres, got {d.dtype} {d.shape}")
        return depth_in_metres(d)
    raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise ImageError(f"cannot decode depth image {p} (not an image file, or corrupt)")
    if raw.ndim != 2 or raw.dtype != np.uint16:
        raise ImageError(f"depth {p} must be a single-channel 16-bit PNG in millimetres, got {raw.dtype} "
                         f"with shape {raw.shape}")
    return depth_in_metres(raw, millimetres=True)
