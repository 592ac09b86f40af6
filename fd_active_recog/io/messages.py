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
    # Raw Bayer mosaics and packed 4:2:2 YUV, as cameras without on-board conversion send them.
    "bayer_rggb8": (1, np.uint8),
    "bayer_bggr8": (1, np.uint8),
    "bayer_gbrg8": (1, np.uint8),
    "bayer_grbg8": (1, np.uint8),
    "yuv422": (2, np.uint8),  # UYVY
    "uyvy": (2, np.uint8),
    "yuv422_yuy2": (2, np.uint8),  # YUYV
    "yuyv": (2, np.uint8),
}
# OpenCV names a Bayer pattern by its second row's first two pixels; ROS by its first row's.
COLOUR_CONVERSIONS = {
    "bayer_rggb8": cv2.COLOR_BayerBG2RGB,
    "bayer_bggr8": cv2.COLOR_BayerRG2RGB,
    "bayer_gbrg8": cv2.COLOR_BayerGR2RGB,
    "bayer_grbg8": cv2.COLOR_BayerGB2RGB,
    "yuv422": cv2.COLOR_YUV2RGB_UYVY,
    "uyvy": cv2.COLOR_YUV2RGB_UYVY,
    "yuv422_yuy2": cv2.COLOR_YUV2RGB_YUY2,
    "yuyv": cv2.COLOR_YUV2RGB_YUY2,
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
    elif msg.encoding in COLOUR_CONVERSIONS:
        if msg.encoding in ("yuv422", "uyvy", "yuv422_yuy2", "yuyv") and msg.width % 2:
            raise ImageError(f"{msg.encoding} needs an even width, got {msg.width}")
        out = cv2.cvtColor(np.ascontiguousarray(out), COLOUR_CONVERSIONS[msg.encoding])
    return out


DEPTH_ENCODINGS = ("32FC1", "16UC1")  # REP 118: float metres, or unsigned millimetres


def depth_to_metres(msg) -> np.ndarray:
    """A depth Image as float32 metres, NaN for no return: 32FC1 (metres) or 16UC1 (millimetres)."""
    if msg.encoding not in DEPTH_ENCODINGS:
        raise ImageError(f"unsupported depth encoding {msg.encoding!r} (accepted: 32FC1 metres, 16UC1 millimetres)")
    from .images import depth_in_metres

    return depth_in_metres(image_to_array(msg), millimetres=msg.encoding == "16UC1")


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


def camera_info_to_intrinsics(msg, rectified: bool = False) -> CameraIntrinsics:
    """Intrinsics of a CameraInfo message (binning and region of interest applied).

    `rectified`: the images are an `image_rect` stream, already undistorted with P: then P's left
    3x3 is the camera matrix and there is no distortion (D would otherwise be applied twice).
    """
    roi = msg.roi
    P = list(msg.p)
    k = P[0:3] + P[4:7] + P[8:11] if rectified else list(msg.k)
    return intrinsics_from_dict({
        "width": msg.width, "height": msg.height, "k": k, "d": [] if rectified else list(msg.d),
        "distortion_model": msg.distortion_model, "binning_x": msg.binning_x, "binning_y": msg.binning_y,
        "roi": {"x_offset": roi.x_offset, "y_offset": roi.y_offset, "width": roi.width, "height": roi.height},
    })


def stamp_ns(stamp) -> int:
    """builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
