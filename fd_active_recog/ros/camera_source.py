"""Shared base of the nodes that stand for a camera on an arm (virtual camera, simulated arm):
the known object they show, their camera topics, `next_view` requests and a worker thread."""

from __future__ import annotations

import threading

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from ..camera import intrinsics_for_fov
from ..cli import default_config_path
from ..errors import ConfigError
from ..models import ObjectModel, load_objects_config
from .conversions import array_to_image, intrinsics_to_camera_info, pose_stamped, pose_to_matrix
from .qos import COMMAND, SENSOR


class CameraSourceNode(Node):
    """Declares the common parameters, picks the object, publishes frames, takes requests.

    Subclasses implement `run()`, which owns every resource that must stay on one thread (an
    OpenGL context, a pybullet client) and calls `publish_frame` at the node's rate.
    """

    def __init__(self, name: str, rate: float, noise: float, with_depth: bool, **kwargs) -> None:
        super().__init__(name, **kwargs)
        self.declare_parameter("config", str(default_config_path()))
        self.declare_parameter("object", "")  # empty: a random object of the config
        self.declare_parameter("seed", 0)
        self.declare_parameter("rate", rate)
        self.declare_parameter("width", 640)
        self.declare_parameter("height", 480)
        self.declare_parameter("hfov_deg", 60.0)
        self.declare_parameter("noise", noise)
        self.declare_parameter("frame_id", "camera_optical")
        self.declare_parameter("world_frame", "world")
        self.declare_parameter("reliable", False)  # reliable camera streams (e.g. for lossless recording)
        self.rng = np.random.default_rng(int(self.get_parameter("seed").value))
        self.model = self._choose_model()
        self.camera = intrinsics_for_fov(int(self.get_parameter("width").value),
                                         int(self.get_parameter("height").value),
                                         float(self.get_parameter("hfov_deg").value))
        self._lock = threading.Lock()
        self._request: np.ndarray | None = None
        qos = COMMAND if bool(self.get_parameter("reliable").value) else SENSOR
        self.image_pub = self.create_publisher(Image, "camera/image_raw", qos)
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera_info", qos)
        self.pose_pub = self.create_publisher(PoseStamped, "camera/pose", qos)
        self.depth_pub = self.create_publisher(Image, "camera/depth/image_raw", qos) if with_depth else None
        self.create_subscription(PoseStamped, "next_view", self._on_next_view, COMMAND)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _choose_model(self) -> ObjectModel:
        config = str(self.get_parameter("config").value or default_config_path())
        models, _ = load_objects_config(config)
        name = str(self.get_parameter("object").value)
        if not name:
            return models[int(self.rng.integers(len(models)))]
        chosen = [m for m in models if m.name == name]
        if not chosen:
            raise ConfigError(f"object {name!r} is not in {config}")
        return chosen[0]

    def start(self) -> None:
        """Start the worker thread (call at the end of the subclass constructor)."""
        self._thread = threading.Thread(target=self._guarded_run, name=self.get_name(), daemon=True)
        self._thread.start()

    def _guarded_run(self) -> None:
        try:
            self.run()
        except RCLError:
            pass  # the context went down during shutdown

    def run(self) -> None:
        """The frame loop; runs on the worker thread."""
        raise NotImplementedError

    @property
    def running(self) -> bool:
        """False once the node is shutting down."""
        return not self._stop.is_set() and rclpy.ok()

    def wait(self, seconds: float) -> None:
        """Sleep up to `seconds`, waking early on shutdown."""
        self._stop.wait(max(seconds, 0.0))

    def _on_next_view(self, msg: PoseStamped) -> None:
        try:
            T = pose_to_matrix(msg.pose)
        except ValueError as exc:
            self.get_logger().error(f"ignoring next_view: {exc}")
            return
        with self._lock:
            self._request = T

    def take_request(self) -> np.ndarray | None:
        """The latest `next_view` not yet taken, or None."""
        with self._lock:
            request, self._request = self._request, None
        return request

    def publish_frame(self, rgb: np.ndarray, T_world_cam: np.ndarray, depth: np.ndarray | None = None,
                      encoding: str = "rgb8"):
        """camera_info, camera pose, depth and image with one stamp; returns the stamp."""
        stamp = self.get_clock().now().to_msg()
        optical = str(self.get_parameter("frame_id").value)
        self.info_pub.publish(intrinsics_to_camera_info(self.camera, optical, stamp))
        self.pose_pub.publish(pose_stamped(T_world_cam, str(self.get_parameter("world_frame").value), stamp))
        if depth is not None and self.depth_pub is not None:
            self.depth_pub.publish(array_to_image(depth, "32FC1", optical, stamp))
        self.image_pub.publish(array_to_image(rgb, encoding, optical, stamp))
        return stamp

    def destroy_node(self) -> None:
        """Stop the worker thread first."""
        self._stop.set()
        if self._thread is not None and self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=3.0)
        super().destroy_node()
