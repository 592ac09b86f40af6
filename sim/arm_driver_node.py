"""Arm driver node: the simulated RX90-like arm with its flange camera.

Subscribes `next_view`; solves IK for the requested optical-frame pose (or, when that is out of
reach, for the nearest reachable pose looking at the same point), moves there with interpolated
joint motion (publishing `joint_states`), and publishes `camera/image_raw`, `camera/camera_info`,
`camera/pose` (the pose actually reached) and `camera/depth/image_raw` (32FC1, metres) with one
stamp per frame at a fixed rate.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String

from fd_active_recog.camera import intrinsics_for_fov
from fd_active_recog.cli import default_config_path
from fd_active_recog.errors import ConfigError
from fd_active_recog.geometry import make_transform, rot_z
from fd_active_recog.models import load_objects_config
from fd_active_recog.nbv import camera_pose
from fd_active_recog.ros.conversions import array_to_image, intrinsics_to_camera_info, pose_stamped, pose_to_matrix
from fd_active_recog.ros.node_main import spin_node
from fd_active_recog.ros.qos import COMMAND, SENSOR
from fd_active_recog.viewsphere import view_sphere_for_count


def segmentation_iou(frame) -> float:
    """IoU of the recognizer's segmentation (largest outer contour, filled) with the true mask."""
    import cv2

    from fd_active_recog.contour import extract_contour

    contour = extract_contour(frame.rgb)
    if contour.polygon is None:
        return 0.0
    filled = np.zeros_like(frame.object_mask)
    cv2.fillPoly(filled, [np.round(contour.polygon).astype(np.int32)], 1)
    truth = frame.object_mask.astype(bool)
    return float((filled.astype(bool) & truth).sum() / max((filled.astype(bool) | truth).sum(), 1))


def resting_pose(model, rng: np.random.Generator, yaw: float | None = None) -> np.ndarray:
    """T_world_centred of the object standing upright on the table top (z = 0), random yaw."""
    R = rot_z(rng.uniform(-np.pi, np.pi) if yaw is None else yaw)
    lowest = (model.vertices @ R.T)[:, 2].min()
    return make_transform(R, [0.0, 0.0, -lowest])


class SimArmNode(Node):
    """pybullet arm + camera behind the camera topics and `next_view`."""

    def __init__(self, **kwargs) -> None:
        super().__init__("sim_arm", **kwargs)
        self.declare_parameter("config", str(default_config_path()))
        self.declare_parameter("object", "")
        self.declare_parameter("seed", 0)
        self.declare_parameter("rate", 5.0)
        self.declare_parameter("width", 640)
        self.declare_parameter("height", 480)
        self.declare_parameter("hfov_deg", 60.0)
        self.declare_parameter("noise", 2.0)
        self.declare_parameter("base_xy", [-0.5, 0.0])
        self.declare_parameter("joint_speed", 1.5)  # rad/s of the fastest joint
        self.declare_parameter("look_distance", 0.45)  # where a request looks: this far along its z axis
        self.declare_parameter("start_direction", [0.0, 0.5, 0.85])
        self.declare_parameter("frame_id", "camera_optical")
        self.declare_parameter("world_frame", "world")
        self.declare_parameter("reliable", False)
        rng = np.random.default_rng(int(self.get_parameter("seed").value))
        models, _ = load_objects_config(str(self.get_parameter("config").value or default_config_path()))
        name = str(self.get_parameter("object").value)
        chosen = [m for m in models if m.name == name] if name else [models[int(rng.integers(len(models)))]]
        if not chosen:
            raise ConfigError(f"object {name!r} is not in the objects config")
        self.model = chosen[0]
        self.T_world_centred = resting_pose(self.model, rng)
        self.camera = intrinsics_for_fov(int(self.get_parameter("width").value),
                                         int(self.get_parameter("height").value),
                                         float(self.get_parameter("hfov_deg").value))
        self._rng = rng
        self._lock = threading.Lock()
        self._request: np.ndarray | None = None
        qos = COMMAND if bool(self.get_parameter("reliable").value) else SENSOR
        self.image_pub = self.create_publisher(Image, "camera/image_raw", qos)
        self.depth_pub = self.create_publisher(Image, "camera/depth/image_raw", qos)
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera_info", qos)
        self.pose_pub = self.create_publisher(PoseStamped, "camera/pose", qos)
        self.joints_pub = self.create_publisher(JointState, "joint_states", COMMAND)
        # The simulator's truth, for demos and benchmarks: object name and its own frame in world.
        self.truth_pub = self.create_publisher(String, "~/ground_truth", COMMAND)
        self.create_subscription(PoseStamped, "next_view", self._on_next_view, COMMAND)
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="sim", daemon=True)
        self._thread.start()
        self.get_logger().info(f"simulated arm with {self.model.name!r} on the table")

    def _on_next_view(self, msg: PoseStamped) -> None:
        try:
            T = pose_to_matrix(msg.pose)
        except ValueError as exc:
            self.get_logger().error(f"ignoring next_view: {exc}")
            return
        with self._lock:
            self._request = T

    def _reachable_goal(self, scene, T: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
        """Joints for T, else for the nearest reachable pose looking at the same point."""
        q = scene.solve_ik(T)
        if q is not None:
            return q, T
        look = float(self.get_parameter("look_distance").value)
        target = T[:3, 3] + look * T[:3, 2]
        d0 = -T[:3, 2]
        dirs = view_sphere_for_count(642).directions
        dirs = dirs[dirs[:, 2] > 0.05]
        for d in dirs[np.argsort(-(dirs @ d0))][:60]:
            T_alt = camera_pose(target, d, look)
            q = scene.solve_ik(T_alt)
            if q is not None:
                return q, T_alt
        return None, T

    def _loop(self) -> None:
        from .scene import SimScene  # pybullet belongs to this thread

        scene = SimScene(self.model, self.T_world_centred, self.camera,
                         tuple(self.get_parameter("base_xy").value), float(self.get_parameter("noise").value),
                         self._rng)
        start = np.asarray(self.get_parameter("start_direction").value, float)
        q_goal, _ = self._reachable_goal(scene, camera_pose(self.T_world_centred[:3, 3], start / np.linalg.norm(start),
                                                            float(self.get_parameter("look_distance").value)))
        if q_goal is not None:
            scene.q = q_goal
            scene.set_joints(q_goal)
        self._ready.set()
        period = 1.0 / float(self.get_parameter("rate").value)
        names = [f"joint_{i + 1}" for i in range(6)]
        try:
            while not self._stop.is_set() and rclpy.ok():
                t0 = time.monotonic()
                with self._lock:
                    request, self._request = self._request, None
                if request is not None:
                    q, T_goal = self._reachable_goal(scene, request)
                    if q is None:
                        self.get_logger().warn("next_view is out of reach and no reachable pose is near: staying")
                    else:
                        if not np.allclose(T_goal, request):
                            self.get_logger().info("next_view out of reach: moving to the nearest reachable pose")
                        q_goal = q
                if q_goal is not None:
                    step = float(self.get_parameter("joint_speed").value) * period
                    delta = q_goal - scene.q
                    scale = min(1.0, step / max(np.abs(delta).max(), 1e-9))
                    scene.q = scene.q + scale * delta
                    scene.set_joints(scene.q)
                T = scene.camera_pose()
                frame = scene.render(T)
                stamp = self.get_clock().now().to_msg()
                world, optical = str(self.get_parameter("world_frame").value), str(self.get_parameter("frame_id").value)
                js = JointState(name=names, position=[float(v) for v in scene.q])
                js.header.stamp = stamp
                self.joints_pub.publish(js)
                self.info_pub.publish(intrinsics_to_camera_info(self.camera, optical, stamp))
                self.pose_pub.publish(pose_stamped(T, world, stamp))
                self.depth_pub.publish(array_to_image(frame.depth, "32FC1", optical, stamp))
                self.image_pub.publish(array_to_image(frame.rgb, "rgb8", optical, stamp))
                truth = self.T_world_centred @ make_transform(np.eye(3), -self.model.centre)
                self.truth_pub.publish(String(data=json.dumps(
                    {"object": self.model.name, "T_world_obj": truth.tolist(),
                     "segmentation_iou": segmentation_iou(frame)})))
                self._stop.wait(max(period - (time.monotonic() - t0), 0.0))
        except RCLError:
            pass  # the context went down during shutdown
        finally:
            scene.close()

    def destroy_node(self) -> None:
        """Stop the simulation thread first."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=3.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console entry point (`fd-sim-arm`, `ros2 run fd_active_recog sim_arm`)."""
    return spin_node(SimArmNode, args)
