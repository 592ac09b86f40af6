"""numpy -> message builders (no cv_bridge here); the readers live in fd_active_recog.io.messages."""

from __future__ import annotations

import array

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo, Image

from ..errors import ImageError
from ..geometry.camera import CameraIntrinsics
from ..io.messages import (  # noqa: F401  (re-exported: the readers are ROS-free)
    ENCODINGS,
    camera_info_to_intrinsics,
    compressed_to_array,
    depth_to_metres,
    image_to_array,
    pose_to_matrix,
    stamp_ns,
)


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


