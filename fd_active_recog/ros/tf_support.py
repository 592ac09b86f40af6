"""Camera poses from TF, and the recognised object as a TF frame, where tf2_ros is installed.

tf2_ros comes with a ROS install; the PyPI wheels this package is tested with lack it, so every
use is optional: `available()` says whether it can be imported, and nothing here is imported at
module load.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from ..io.messages import pose_to_matrix


def available() -> bool:
    """True when tf2_ros can be imported."""
    try:
        import tf2_ros  # noqa: F401
    except ImportError:
        return False
    return True


def transform_to_matrix(transform) -> np.ndarray:
    """4x4 matrix of a geometry_msgs/Transform (translation, rotation)."""
    return pose_to_matrix(SimpleNamespace(position=transform.translation, orientation=transform.rotation))


class TfPoses:
    """Looks up the camera's optical frame in the world frame at an image's stamp."""

    def __init__(self, node) -> None:
        import tf2_ros

        self._tf2 = tf2_ros
        self.buffer = tf2_ros.Buffer()
        self.listener = tf2_ros.TransformListener(self.buffer, node)

    def lookup(self, world_frame: str, frame_id: str, stamp) -> np.ndarray | None:
        """T_world_cam at `stamp` (a builtin_interfaces/Time), or None while TF does not have it yet."""
        from rclpy.time import Time

        try:
            t = self.buffer.lookup_transform(world_frame, frame_id, Time.from_msg(stamp))
        except (self._tf2.LookupException, self._tf2.ConnectivityException, self._tf2.ExtrapolationException):
            return None
        return transform_to_matrix(t.transform)


class TfBroadcaster:
    """Broadcasts a pose as a TF frame (the recognised object in the world)."""

    def __init__(self, node) -> None:
        import tf2_ros

        self._node = node
        self._broadcaster = tf2_ros.TransformBroadcaster(node)

    def send(self, T: np.ndarray, parent: str, child: str, stamp) -> None:
        """Broadcast `child` at pose T in `parent`."""
        from geometry_msgs.msg import TransformStamped

        from .conversions import matrix_to_pose

        pose = matrix_to_pose(T)
        msg = TransformStamped()
        msg.header.frame_id, msg.header.stamp, msg.child_frame_id = parent, stamp, child
        msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (
            pose.position.x, pose.position.y, pose.position.z)
        msg.transform.rotation = pose.orientation
        self._broadcaster.sendTransform(msg)
