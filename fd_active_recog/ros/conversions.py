"""Message <-> numpy conversions (no cv_bridge here): images, camera poses, camera info."""

from __future__ import annotations

import array

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo, Image

from ..camera import CameraIntrinsics
from ..errors import CameraInfoError, ImageError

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


def image_to_array(msg: Image) -> np.ndarray:
    """Pixel array of an Image: (H, W) or (H, W, C) in RGB order for colour encodings."""
    if msg.encoding not in ENCODINGS:
        raise ImageError(
            f"unsupported image encoding {msg.encoding!r} (accepted: rgb8, bgr8, mono8, rgba8, bgra8, mono16)"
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


def array_to_image(pixels: np.ndarray, encoding: str = "rgb8", frame_id: str = "", stamp=None) -> Image:
    """Image message of an array (RGB for colour encodings); data assigned from array.array (fast)."""
    if encoding not in ENCODINGS:
        raise ImageError(f"unsupported image encoding {encoding!r}")
    channels, dtype = ENCODINGS[encoding]
    px = np.asarray(pixels)
    if encoding == "bgr8":
        px = px[:, :, [2, 1, 0]]
    elif encoding == "bgra8":
        px = px[:, :, [2, 1, 0, 3]]
    px = np.ascontiguousarray(px.astype(dtype, copy=False))
    msg = Image()
    msg.height, msg.width = int(px.shape[0]), int(px.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = msg.width * channels * np.dtype(dtype).itemsize
    msg.data = array.array("B", px.tobytes())
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    return msg


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """4x4 transform of a geometry_msgs/Pose."""
    q = pose.orientation
    quat = np.array([q.x, q.y, q.z, q.w])
    n = np.linalg.norm(quat)
    if not np.isfinite(quat).all() or n < 1e-9:
        raise ValueError("pose orientation is not a valid quaternion")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat / n).as_matrix()
    T[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    return T


def matrix_to_pose(T: np.ndarray) -> Pose:
    """geometry_msgs/Pose of a 4x4 transform."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    o = pose.orientation
    o.x, o.y, o.z, o.w = float(x), float(y), float(z), float(w)
    return pose


def pose_stamped(T: np.ndarray, frame_id: str, stamp) -> PoseStamped:
    """PoseStamped of a 4x4 transform."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.pose = matrix_to_pose(T)
    return msg


def camera_info_to_intrinsics(msg: CameraInfo) -> CameraIntrinsics:
    """Intrinsics of a CameraInfo message."""
    K = np.asarray(msg.k, dtype=float).reshape(3, 3)
    if msg.width == 0 or msg.height == 0 or K[0, 0] <= 0:
        raise CameraInfoError("camera_info has no image size or focal length")
    return CameraIntrinsics(
        int(msg.width), int(msg.height), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
        msg.distortion_model or "plumb_bob", tuple(float(d) for d in msg.d),
    )


def intrinsics_to_camera_info(cam: CameraIntrinsics, frame_id: str = "", stamp=None) -> CameraInfo:
    """CameraInfo message of intrinsics."""
    msg = CameraInfo()
    msg.width, msg.height = cam.width, cam.height
    msg.k = cam.K.ravel().tolist()
    msg.d = list(cam.distortion) or [0.0] * 5
    msg.distortion_model = cam.distortion_model or "plumb_bob"
    msg.r = np.eye(3).ravel().tolist()
    msg.p = np.hstack([cam.K, np.zeros((3, 1))]).ravel().tolist()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    return msg


def stamp_ns(stamp) -> int:
    """builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
