"""Virtual camera node: a rendered camera around one known object, driven by `next_view`.

It stands for a camera on an arm without the arm: requests outside the reachable set go to the
nearest reachable viewpoint (as an arm that stops short), and every frame carries the pose it
was really taken from. Publishes `camera/image_raw`, `camera/camera_info`, `camera/pose` with
one stamp per frame, at a fixed rate.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy._rclpy_pybind11 import RCLError
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from ..camera import intrinsics_for_fov
from ..cli import default_config_path
from ..episodes import Truth, VirtualCamera
from ..errors import ConfigError
from ..geometry import make_transform, random_rotation
from ..models import load_objects_config
from ..nbv import Reachability, camera_pose
from .conversions import array_to_image, intrinsics_to_camera_info, pose_stamped, pose_to_matrix
from .node_main import spin_node
from .qos import COMMAND, SENSOR


class VirtualCameraNode(Node):
    """Renders the object from the current camera pose and moves on request."""

    def __init__(self, **kwargs) -> None:
        super().__init__("virtual_camera", **kwargs)
        self.declare_parameter("config", str(default_config_path()))
        self.declare_parameter("object", "")  # empty: a random object of the config
        self.declare_parameter("seed", 0)
        self.declare_parameter("rate", 10.0)
        self.declare_parameter("encoding", "rgb8")
        self.declare_parameter("width", 640)
        self.declare_parameter("height", 480)
        self.declare_parameter("hfov_deg", 60.0)
        self.declare_parameter("noise", 3.0)
        self.declare_parameter("distance", 0.45)
        self.declare_parameter("start_direction", [0.5, 0.3, 0.8])
        self.declare_parameter("elevation_min_deg", 10.0)
        self.declare_parameter("elevation_max_deg", 85.0)
        self.declare_parameter("frame_id", "camera_optical")
        self.declare_parameter("world_frame", "world")
        self.declare_parameter("reliable", False)  # reliable camera streams (e.g. for lossless recording)

        rng = np.random.default_rng(int(self.get_parameter("seed").value))
        models, _ = load_objects_config(str(self.get_parameter("config").value or default_config_path()))
        name = str(self.get_parameter("object").value)
        if name:
            chosen = [m for m in models if m.name == name]
            if not chosen:
                raise ConfigError(f"object {name!r} is not in {self.get_parameter('config').value}")
            model = chosen[0]
        else:
            model = models[int(rng.integers(len(models)))]
        self.truth = Truth(model, make_transform(random_rotation(rng), np.zeros(3)))
        self.camera = intrinsics_for_fov(
            int(self.get_parameter("width").value), int(self.get_parameter("height").value),
            float(self.get_parameter("hfov_deg").value),
        )
        reach = Reachability(
            elevation_min_deg=float(self.get_parameter("elevation_min_deg").value),
            elevation_max_deg=float(self.get_parameter("elevation_max_deg").value),
            distance=float(self.get_parameter("distance").value),
        )
        from ..viewsphere import view_sphere_for_count

        self._rng = rng
        self._reach = reach
        self._directions = view_sphere_for_count(1280).directions
        self.vcam: VirtualCamera | None = None  # made on the render thread, which owns the GL context
        start = np.asarray(self.get_parameter("start_direction").value, float)
        self._lock = threading.Lock()
        self._requested = camera_pose(np.zeros(3), start / np.linalg.norm(start), reach.distance)
        group = MutuallyExclusiveCallbackGroup()
        qos = COMMAND if bool(self.get_parameter("reliable").value) else SENSOR
        self.image_pub = self.create_publisher(Image, "camera/image_raw", qos)
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera_info", qos)
        self.pose_pub = self.create_publisher(PoseStamped, "camera/pose", qos)
        self.create_subscription(PoseStamped, "next_view", self._on_next_view, COMMAND, callback_group=group)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._render_loop, name="render", daemon=True)
        self._thread.start()
        self.get_logger().info(f"virtual camera around {model.name!r}")

    def _on_next_view(self, msg: PoseStamped) -> None:
        try:
            T = pose_to_matrix(msg.pose)
        except ValueError as exc:
            self.get_logger().error(f"ignoring next_view: {exc}")
            return
        with self._lock:
            self._requested = T

    def _render_loop(self) -> None:
        # OpenGL contexts belong to one thread: all rendering happens here.
        self.vcam = VirtualCamera(self.truth, self.camera, self._reach, self._rng,
                                  float(self.get_parameter("noise").value), self._directions)
        period = 1.0 / float(self.get_parameter("rate").value)
        while not self._stop.is_set() and rclpy.ok():
            t0 = time.monotonic()
            try:
                self._publish()
            except RCLError:  # the context went down (shutdown) between check and publish
                break
            self._stop.wait(max(period - (time.monotonic() - t0), 0.0))

    def destroy_node(self) -> None:
        """Stop rendering before the node goes."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        super().destroy_node()

    def _publish(self) -> None:
        with self._lock:
            T = self._requested
        image, T_taken = self.vcam.capture(T)
        stamp = self.get_clock().now().to_msg()
        frame = str(self.get_parameter("frame_id").value)
        self.info_pub.publish(intrinsics_to_camera_info(self.camera, frame, stamp))
        self.pose_pub.publish(pose_stamped(T_taken, str(self.get_parameter("world_frame").value), stamp))
        self.image_pub.publish(array_to_image(image, str(self.get_parameter("encoding").value), frame, stamp))


def main(args: list[str] | None = None) -> int:
    """Console entry point (`fd-virtual-camera`, `ros2 run fd_active_recog virtual_camera`)."""
    return spin_node(VirtualCameraNode, args)
