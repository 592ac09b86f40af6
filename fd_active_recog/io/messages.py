"""Reading ROS messages into numpy, duck-typed: works on rclpy messages and on messages
deserialised by rosbags alike, so the live node and offline bag replay share one reader."""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ImageError
from ..geometry.camera import CameraIntrinsics, intrinsics_from_dict

# encoding -> (channels, dtype, order of channels as stored)
ENCODINGS = {
    "rgb8": (3, np.uint8),
    "bgr8": (3, np.uint8),
    "rgba8": (4, np.uint8),
    "bgra8": (4, np.uint8),
    "mono8": (1, np.uint8),
    "8UC1": (1, np.uint8),
    "8UC3": (3, np.uint8),
    "mono16": (1, np.uint16),
    "16UC1": (1, np.uint16),
    "32FC1": (1, np.float32),
}


def image_to_array(msg) -> np.ndarray:
    """Pixel array of an Image: (H, W) or (H, W, C) in RGB order for colour encodings."""
    if msg.encoding not in ENCODINGS:
        raise ImageError(
            f"unsupported image encoding {msg.encoding!r} (accepted: {', '.join(ENCODINGS)})"
        )
    if msg.width == 0 or msg.height == 0:
        raise ImageError(f"empty image frame ({msg.width}x{msg.height})")
    channels, dtype = ENCODINGS[msg.encoding]
    itemsize = np.dtype(dtype).itemsize
    row = msg.width * channels * itemsize
    step = msg.step or row
    data = np.asarray(msg.data, np.uint8) if isinstance(msg.data, list) else np.frombuffer(msg.data, np.uint8)
    if step < row or len(data) < step * msg.height:
        raise ImageError(
            f"image data too short: {len(data)} bytes for {msg.width}x{msg.height} {msg.encoding} with step {step}"
        )
    rows = data[: step * msg.height].reshape(msg.height, step)[:, :row]
    out = np.ascontiguousarray(rows).view(dtype)
    if msg.is_bigendian and itemsize > 1:
        out = out.byteswap()
    out = out.reshape(msg.height, msg.width, channels) if channels > 1 else out.reshape(msg.height, msg.width)
    if msg.encoding in ("bgr8", "bgra8"):
        out = out[:, :, [2, 1, 0]]
    elif msg.encoding == "rgba8":
        out = out[:, :, :3]
    return out


def compressed_to_array(msg) -> np.ndarray:
    """Pixels of a sensor_msgs/CompressedImage (JPEG or PNG), RGB or grey."""
    data = np.asarray(msg.data, np.uint8) if isinstance(msg.data, list) else np.frombuffer(msg.data, np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if len(data) else None
    if img is None:
        raise ImageError(f"cannot decode compressed image (format {msg.format!r})")
    if img.ndim == 3:
        img = cv2.cvtColor(img[:, :, :3], cv2.COLOR_BGR2RGB)
    return img


def pose_to_matrix(pose) -> np.ndarray:
    """4x4 transform of a geometry_msgs/Pose."""
    q = pose.orientation
    quat = np.array([q.x, q.y, q.z, q.w])
    n = np.linalg.norm(quat)
    if not np.isfinite(quat).all() or n < 1e-9:
        raise ValueError("pose orientation is not a valid quaternion")
    position = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)
    if not np.isfinite(position).all():
        raise ValueError(f"pose position is not finite: {position.tolist()}")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat / n).as_matrix()
    T[:3, 3] = position
    return T


def camera_info_to_intrinsics(msg) -> CameraIntrinsics:
    """Intrinsics of a CameraInfo message (binning and region of interest applied)."""
    roi = msg.roi
    return intrinsics_from_dict({
        "width": msg.width, "height": msg.height, "k": list(msg.k), "d": list(msg.d),
        "distortion_model": msg.distortion_model, "binning_x": msg.binning_x, "binning_y": msg.binning_y,
        "roi": {"x_offset": roi.x_offset, "y_offset": roi.y_offset, "width": roi.width, "height": roi.height},
    })


def stamp_ns(stamp) -> int:
    """builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
