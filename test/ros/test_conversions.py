"""Message conversions at the ROS edge (no DDS needed)."""

import numpy as np
import pytest

from fd_active_recog.errors import ImageError
from fd_active_recog.geometry.camera import CameraIntrinsics
from fd_active_recog.geometry.frames import make_transform, random_rotation
from fd_active_recog.ros.conversions import (
    array_to_image,
    camera_info_to_intrinsics,
    image_to_array,
    intrinsics_to_camera_info,
    matrix_to_pose,
    pose_to_matrix,
)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8"])
def test_colour_images_round_trip_in_rgb(encoding):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    px = np.dstack([rgb, np.full((48, 64), 255, np.uint8)]) if encoding.endswith("a8") else rgb
    msg = array_to_image(px, encoding)
    np.testing.assert_array_equal(image_to_array(msg)[:, :, :3], rgb)


def test_mono_and_padded_rows():
    grey = np.arange(48 * 64, dtype=np.uint16).reshape(48, 64) % 256
    msg = array_to_image(grey.astype(np.uint8), "mono8")
    padded = bytes(msg.data)
    rows = [padded[i * 64 : (i + 1) * 64] + b"\0" * 16 for i in range(48)]
    msg.data = b"".join(rows)
    msg.step = 80
    np.testing.assert_array_equal(image_to_array(msg), grey)


def test_bad_images():
    msg = array_to_image(np.zeros((10, 10, 3), np.uint8), "rgb8")
    msg.encoding = "nv12"
    with pytest.raises(ImageError, match="unsupported image encoding"):
        image_to_array(msg)
    odd = array_to_image(np.zeros((10, 9, 2), np.uint8), "8UC1")
    odd.encoding, odd.step = "yuv422", 18
    with pytest.raises(ImageError, match="even width"):
        image_to_array(odd)
    msg = array_to_image(np.zeros((10, 10, 3), np.uint8), "rgb8")
    msg.width = msg.height = 0
    with pytest.raises(ImageError, match="empty"):
        image_to_array(msg)
    msg = array_to_image(np.zeros((10, 10, 3), np.uint8), "rgb8")
    msg.data = bytes(50)
    with pytest.raises(ImageError, match="too short"):
        image_to_array(msg)


def test_pose_round_trip():
    T = make_transform(random_rotation(np.random.default_rng(1)), [0.1, -0.2, 0.3])
    np.testing.assert_allclose(pose_to_matrix(matrix_to_pose(T)), T, atol=1e-12)


def test_poses_that_would_hang_inverse_kinematics_are_refused():
    """pybullet's IK never returns on a NaN target: the arm must never be handed one."""
    pose = matrix_to_pose(np.eye(4))
    pose.position.x = float("nan")
    with pytest.raises(ValueError, match="position"):
        pose_to_matrix(pose)
    pose = matrix_to_pose(np.eye(4))
    pose.orientation.w = 0.0
    with pytest.raises(ValueError, match="quaternion"):
        pose_to_matrix(pose)


def test_camera_info_round_trip():
    cam = CameraIntrinsics(640, 480, 500.0, 501.0, 320.5, 240.5, "plumb_bob", (0.1, 0.0, 0.0, 0.0, 0.0))
    assert camera_info_to_intrinsics(intrinsics_to_camera_info(cam)) == cam


COLOUR = (200, 100, 50)  # a flat colour: every demosaicing and 4:2:2 decoding keeps it


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
def test_bayer_mosaics_are_demosaiced_in_ros_pattern_order(pattern):
    channel = {"r": 0, "g": 1, "b": 2}
    mosaic = np.zeros((16, 16), np.uint8)
    for k, (dy, dx) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):  # the pattern's first row, then its second
        mosaic[dy::2, dx::2] = COLOUR[channel[pattern[k]]]
    msg = array_to_image(mosaic, "mono8")
    msg.encoding = f"bayer_{pattern}8"
    rgb = image_to_array(msg)
    assert rgb.shape == (16, 16, 3)
    np.testing.assert_allclose(rgb[4:-4, 4:-4].reshape(-1, 3).mean(axis=0), COLOUR, atol=2)


@pytest.mark.parametrize("encoding,order", [("yuv422", "uyvy"), ("uyvy", "uyvy"), ("yuv422_yuy2", "yuyv"),
                                            ("yuyv", "yuyv")])
def test_packed_yuv_is_decoded(encoding, order):
    r, g, b = COLOUR  # BT.601 studio swing, as cameras send 4:2:2
    y = round(16 + 0.257 * r + 0.504 * g + 0.098 * b)
    u = round(128 - 0.148 * r - 0.291 * g + 0.439 * b)
    v = round(128 + 0.439 * r - 0.368 * g - 0.071 * b)
    pair = [u, y, v, y] if order == "uyvy" else [y, u, y, v]
    packed = np.tile(np.array(pair, np.uint8), (8, 4)).reshape(8, 16)
    msg = array_to_image(packed, "mono8")
    msg.encoding, msg.width = encoding, 8
    rgb = image_to_array(msg)
    assert rgb.shape == (8, 8, 3)
    np.testing.assert_allclose(rgb.reshape(-1, 3).mean(axis=0), COLOUR, atol=3)


def test_a_rectified_stream_takes_p_and_no_distortion():
    raw = CameraIntrinsics(640, 480, 500.0, 505.0, 320.0, 240.0, "plumb_bob", (-0.2, 0.05, 0.0, 0.0, 0.0))
    msg = intrinsics_to_camera_info(raw, "cam")
    msg.p = [480.0, 0.0, 318.0, 0.0, 0.0, 482.0, 241.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert camera_info_to_intrinsics(msg) == raw
    rect = camera_info_to_intrinsics(msg, rectified=True)
    assert (rect.fx, rect.fy, rect.cx, rect.cy) == (480.0, 482.0, 318.0, 241.0) and not rect.has_distortion
