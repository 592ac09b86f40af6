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
