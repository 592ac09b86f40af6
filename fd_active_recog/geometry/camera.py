"""Pinhole camera intrinsics, read from ROS camera_info YAML (camera_calibration_parsers format)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml

from ..config import read_yaml
from ..errors import CameraInfoError

SUPPORTED_DISTORTION = ("plumb_bob", "rational_polynomial", "none", "")
DISTORTION_COUNTS = (0, 4, 5, 8, 12, 14)  # what cv2.undistortPoints accepts


@dataclass(frozen=True)
class CameraIntrinsics:
    """Image size, focal lengths and principal point (pixels), and lens distortion."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = "plumb_bob"
    distortion: tuple[float, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise CameraInfoError(f"image size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0 and np.isfinite([self.fx, self.fy]).all()):
            raise CameraInfoError(f"focal lengths must be positive and finite, got fx={self.fx} fy={self.fy}")
        if not np.isfinite([self.cx, self.cy]).all():
            raise CameraInfoError(f"principal point must be finite, got cx={self.cx} cy={self.cy}")
        if self.distortion_model not in SUPPORTED_DISTORTION:
            raise CameraInfoError(
                f"distortion model {self.distortion_model!r} is not supported (use one of plumb_bob, "
                "rational_polynomial or none)"
            )
        if len(self.distortion) not in DISTORTION_COUNTS:
            raise CameraInfoError(
                f"{self.distortion_model or 'plumb_bob'} distortion needs 5 coefficients (rational_polynomial 8; "
                f"OpenCV also takes 4, 12 or 14), got {len(self.distortion)}"
            )
        if not np.isfinite(self.distortion).all():
            raise CameraInfoError(f"distortion coefficients must be finite, got {list(self.distortion)}")

    @property
    def K(self) -> np.ndarray:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        """True when any distortion coefficient is non-zero."""
        return any(abs(c) > 0 for c in self.distortion)

    def size_mismatch(self, image_shape: tuple[int, ...]) -> str | None:
        """Why an image of this shape was not taken with these intrinsics, or None when it may have been."""
        if tuple(image_shape[:2]) == (self.height, self.width):
            return None
        return f"image is {image_shape[1]}x{image_shape[0]} but camera_info says {self.width}x{self.height}"

    def normalize(self, points_px: np.ndarray) -> np.ndarray:
        """Undistorted normalised image coordinates (x/z, y/z) of (n, 2) pixel points."""
        pts = np.asarray(points_px, dtype=np.float64)
        if self.has_distortion:
            und = cv2.undistortPoints(pts.reshape(-1, 1, 2), self.K, np.asarray(self.distortion))
            return und.reshape(-1, 2)
        return (pts - (self.cx, self.cy)) / (self.fx, self.fy)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Pixel coordinates of (n, 3) points in the optical frame (no distortion)."""
        p = np.asarray(points_cam, dtype=np.float64)
        z = p[:, 2]
        return np.column_stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy])

    def to_dict(self) -> dict:
        """ROS camera_info YAML structure."""
        return {
            "image_width": self.width,
            "image_height": self.height,
            "camera_name": "camera",
            "camera_matrix": {"rows": 3, "cols": 3, "data": self.K.ravel().tolist()},
            "distortion_model": self.distortion_model or "plumb_bob",
            "distortion_coefficients": {
                "rows": 1,
                "cols": len(self.distortion) or 5,
                "data": list(self.distortion) or [0.0] * 5,
            },
            "rectification_matrix": {"rows": 3, "cols": 3, "data": np.eye(3).ravel().tolist()},
            "projection_matrix": {
                "rows": 3,
                "cols": 4,
                "data": np.hstack([self.K, np.zeros((3, 1))]).ravel().tolist(),
            },
        }

    def save_yaml(self, path: str | Path) -> None:
        """Write a ROS camera_info YAML file."""
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))


def _matrix(doc: dict, key: str, rows: int, cols: int) -> np.ndarray:
    try:
        data = doc[key]["data"] if isinstance(doc[key], dict) else doc[key]
        return np.asarray(data, dtype=float).reshape(rows, cols)
    except (KeyError, TypeError, ValueError) as exc:
        raise CameraInfoError(f"camera_info: '{key}' must hold {rows}x{cols} numbers ({exc})") from None


def _integer(value, what: str) -> int:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise CameraInfoError(f"camera_info: {what} must be a whole number, got {value!r}") from None
    if not number.is_integer():
        raise CameraInfoError(f"camera_info: {what} must be a whole number, got {value!r}")
    return int(number)


def _binning_and_roi(doc: dict) -> tuple[int, int, dict]:
    """ROS binning (0 counts as 1) and region of interest (all zero: the full image)."""
    bx = _integer(doc.get("binning_x", 0) or 0, "binning_x")
    by = _integer(doc.get("binning_y", 0) or 0, "binning_y")
    if bx < 0 or by < 0:
        raise CameraInfoError(f"camera_info: binning must be >= 0, got {bx}x{by}")
    roi = doc.get("roi") or {}
    if not isinstance(roi, dict):
        raise CameraInfoError("camera_info: 'roi' must be a mapping")
    roi = {k: _integer(roi.get(k, 0) or 0, f"roi.{k}") for k in ("x_offset", "y_offset", "width", "height")}
    return max(bx, 1), max(by, 1), roi


def intrinsics_from_dict(doc: dict) -> CameraIntrinsics:
    """Intrinsics from a parsed camera_info document (ROS YAML keys, or sensor_msgs field names).

    K and D describe the full-resolution raw image; binning and a region of interest, when the
    document has them, give the intrinsics of the image actually sent.
    """
    if not isinstance(doc, dict):
        raise CameraInfoError("camera_info must be a YAML mapping")
    width = doc.get("image_width", doc.get("width"))
    height = doc.get("image_height", doc.get("height"))
    if width is None or height is None:
        raise CameraInfoError("camera_info lacks image_width/image_height")
    width, height = _integer(width, "image_width"), _integer(height, "image_height")
    K = _matrix(doc, "camera_matrix" if "camera_matrix" in doc else "k", 3, 3)
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise CameraInfoError(f"focal lengths must be positive and finite, got fx={K[0, 0]} fy={K[1, 1]} "
                              "(an uncalibrated camera sends zeros)")
    if np.allclose(K[2, :2], 0.0) and np.isfinite(K[2, 2]) and K[2, 2] > 0:
        K = K / K[2, 2]  # a homogeneous matrix: any positive scale is the same camera
    tiny = 1e-9 * max(abs(K[1, 1]), 1.0)
    if not np.allclose(K[2], [0.0, 0.0, 1.0]) or abs(K[1, 0]) > tiny:
        raise CameraInfoError(f"camera_info: camera matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got "
                              f"{K.tolist()}")
    # The model has no skew; a calibration's residual skew of a thousandth of fx moves a pixel at
    # the image edge by well under a pixel, so it is ignored, and anything larger refused.
    if abs(K[0, 1]) > 1e-3 * abs(K[0, 0]):
        raise CameraInfoError(f"camera_info: a skewed camera matrix (K[0][1] = {K[0, 1]}) is not supported")
    dist_doc = doc.get("distortion_coefficients", doc.get("d", []))
    dist = dist_doc.get("data", []) if isinstance(dist_doc, dict) else dist_doc
    model = doc.get("distortion_model", "plumb_bob") or "plumb_bob"
    bx, by, roi = _binning_and_roi(doc)
    if roi["width"] and roi["height"]:
        width, height = roi["width"], roi["height"]
    try:
        return CameraIntrinsics(
            width=width // bx,
            height=height // by,
            fx=float(K[0, 0]) / bx,
            fy=float(K[1, 1]) / by,
            cx=(float(K[0, 2]) - roi["x_offset"]) / bx,
            cy=(float(K[1, 2]) - roi["y_offset"]) / by,
            distortion_model=str(model),
            distortion=tuple(float(c) for c in (dist or [])),
        )
    except (TypeError, ValueError) as exc:
        raise CameraInfoError(f"camera_info: {exc}") from None


def load_camera_info(path: str | Path) -> CameraIntrinsics:
    """Read a ROS camera_info YAML file."""
    return intrinsics_from_dict(read_yaml(path, CameraInfoError, "camera_info file"))


def intrinsics_for_fov(width: int, height: int, hfov_deg: float) -> CameraIntrinsics:
    """Ideal pinhole camera with a given horizontal field of view, principal point at the centre."""
    f = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
    return CameraIntrinsics(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0, "plumb_bob", (0.0,) * 5)
