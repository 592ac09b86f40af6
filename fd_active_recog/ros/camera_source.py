"""Shared base of the nodes that stand for a camera on an arm (virtual camera, simulated arm):
the known object they show, their camera topics, `next_view` requests and a worker thread."""

from __future__ import annotations

import threading
from copy import copy

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from ..config import non_negative
from ..errors import ConfigError
from ..geometry.camera import intrinsics_for_fov
from ..objects.models import ObjectModel, load_objects_config
from ..paths import default_config_path
from .conversions import array_to_image, intrinsics_to_camera_info, pose_stamped, pose_to_matrix
from .node_main import Param, checked_parameter, declare_checked
from .qos import COMMAND, OVERRIDABLE, SENSOR


class CameraSourceNode(Node):
    """Declares the common parameters, picks the object, publishes frames, takes requests.

    Subclasses implement `run()`, which owns every resource that must stay on one thread (an
    OpenGL context, a pybullet client) and calls `publish_frame` at the node's rate.
    """

    RATE = 10.0  # frames per second by default
    NOISE = 3.0  # sensor noise sigma by default, grey levels
    EXTRA_PARAMETERS: dict[str, Param] = {}  # a subclass's own parameters

    @classmethod
    def parameter_spec(cls) -> dict[str, Param]:
        """Every parameter of the node, common and the subclass's own, with its default and rule."""
        return {
            "config": Param("", read_only=True, description="objects YAML; empty: the bundled config/objects.yaml"),
            "object": Param("", read_only=True, description="object to show; empty: a random object of the config"),
            "seed": Param(0, lambda v: v >= 0, "an integer >= 0", read_only=True),
            "rate": Param(cls.RATE, lambda v: 0 < v <= 100, "in (0, 100] Hz", read_only=True),
            "width": Param(640, lambda v: 16 <= v <= 8192, "between 16 and 8192 pixels", read_only=True),
            "height": Param(480, lambda v: 16 <= v <= 8192, "between 16 and 8192 pixels", read_only=True),
            "hfov_deg": Param(60.0, lambda v: 1 <= v <= 170, "between 1 and 170 degrees", read_only=True),
            "noise": Param(cls.NOISE, non_negative, ">= 0 (grey levels)", read_only=True),
            "frame_id": Param("camera_optical", bool, "a frame name"),
            "world_frame": Param("world", bool, "a frame name"),
            "reliable": Param(False, description="reliable camera streams (e.g. for lossless recording)",
                              read_only=True),
            **cls.EXTRA_PARAMETERS,
        }

    def __init__(self, name: str, with_depth: bool, **kwargs) -> None:
        super().__init__(name, **kwargs)
        self._spec = self.parameter_spec()
        declare_checked(self, self._spec)
        self.rng = np.random.default_rng(int(self.param("seed")))
        self.model = self._choose_model()
        self.camera = intrinsics_for_fov(int(self.param("width")),
                                         int(self.param("height")),
                                         float(self.param("hfov_deg")))
        self._lock = threading.Lock()
        self._request: np.ndarray | None = None
        qos = COMMAND if bool(self.param("reliable")) else SENSOR
        self.image_pub = self.create_publisher(Image, "camera/image_raw", copy(qos), **OVERRIDABLE)
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera_info", copy(qos), **OVERRIDABLE)
        self.pose_pub = self.create_publisher(PoseStamped, "camera/pose", copy(qos), **OVERRIDABLE)
        self.depth_pub = (self.create_publisher(Image, "camera/depth/image_raw", copy(qos), **OVERRIDABLE)
                          if with_depth else None)
        self.create_subscription(PoseStamped, "next_view", self._on_next_view, copy(COMMAND), **OVERRIDABLE)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def param(self, name: str):
        """Current value of a parameter, type and range checked."""
        return checked_parameter(self._spec, name, self.get_parameter(name).value)

    def _choose_model(self) -> ObjectModel:
        config = str(self.param("config") or default_config_path())
        models, _ = load_objects_config(config)
        name = str(self.param("object"))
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
        world = str(self.param("world_frame"))
        if msg.header.frame_id and msg.header.frame_id.lstrip("/") != world:
            self.get_logger().warn(f"next_view arrives in frame {msg.header.frame_id!r}, not world_frame {world!r}: "
                                   f"it is taken as a pose in {world!r}", once=True)
        with self._lock:
            self._request = T

    def take_request(self) -> np.ndarray | None:
        """The latest `next_view` not yet taken, or None."""
        with self._lock:
            request, self._request = self._request, None
        return request

    def publish_frame(self, rgb: np.ndarray, T_world_cam: np.ndarray | None, depth: np.ndarray | None = None,
                      encoding: str = "rgb8"):
        """camera_info, camera pose (unless None: poses go out on their own), depth and image with
        one stamp; returns the stamp."""
        stamp = self.get_clock().now().to_msg()
        optical = str(self.param("frame_id"))
        self.info_pub.publish(intrinsics_to_camera_info(self.camera, optical, stamp))
        if T_world_cam is not None:
            self.publish_pose(T_world_cam, stamp)
        if depth is not None and self.depth_pub is not None:
            self.depth_pub.publish(array_to_image(depth, "32FC1", optical, stamp))
        self.image_pub.publish(array_to_image(rgb, encoding, optical, stamp))
        return stamp

    def publish_pose(self, T_world_cam: np.ndarray, stamp=None) -> None:
        """The camera pose on camera/pose, stamped now unless a stamp is given."""
        stamp = stamp if stamp is not None else self.get_clock().now().to_msg()
        self.pose_pub.publish(pose_stamped(T_world_cam, str(self.param("world_frame")), stamp))

    def destroy_node(self) -> None:
        """Stop the worker thread first."""
        self._stop.set()
        if self._thread is not None and self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=3.0)
        super().destroy_node()
