"""Arm driver node: the simulated RX90-like arm with its flange camera.

Subscribes `next_view`; solves IK for the requested optical-frame pose (or, when that is out of
reach, for the nearest reachable pose looking at the same point), moves there with interpolated
joint motion along a path checked for collisions (straight, or by way of the ready pose),
publishing `joint_states`, and publishes `camera/image_raw`, `camera/camera_info`,
`camera/pose` (the pose actually reached) and `camera/depth/image_raw` (32FC1, metres) with one
stamp per frame at a fixed rate.
"""

from __future__ import annotations

import json
import time
from typing import NoReturn

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ..active.nbv import camera_pose
from ..config import finite_vector, nonzero_vector, positive
from ..geometry.frames import make_transform, own_from_centred, rot_z
from ..geometry.viewsphere import view_sphere_for_count
from ..ros.camera_source import CameraSourceNode
from ..ros.node_main import Param, node_process_main
from ..ros.qos import COMMAND


def segmentation_iou(frame) -> float:
    """IoU of the recognizer's segmentation (largest outer contour, filled) with the true mask."""
    import cv2

    from ..objects.render import silhouette_iou
    from ..silhouette.contour import extract_contour

    contour = extract_contour(frame.rgb)
    if contour.polygon is None:
        return 0.0
    filled = np.zeros_like(frame.object_mask)
    cv2.fillPoly(filled, [np.round(contour.polygon).astype(np.int32)], 1)
    return float(silhouette_iou(filled.astype(bool), frame.object_mask.astype(bool)))


def resting_pose(model, rng: np.random.Generator, yaw: float | None = None) -> np.ndarray:
    """T_world_centred of the object standing upright on the table top (z = 0), random yaw."""
    R = rot_z(rng.uniform(-np.pi, np.pi) if yaw is None else yaw)
    lowest = (model.vertices @ R.T)[:, 2].min()
    return make_transform(R, [0.0, 0.0, -lowest])


class SimArmNode(CameraSourceNode):
    """pybullet arm + camera behind the camera topics and `next_view`."""

    RATE = 5.0  # TinyRenderer at 640x480 takes about 0.1 s a frame
    NOISE = 2.0
    EXTRA_PARAMETERS = {
        "base_xy": Param([-0.5, 0.0], finite_vector(2), "two numbers (metres)", read_only=True),
        "joint_speed": Param(1.5, positive, "positive (rad/s of the fastest joint)"),
        "look_distance": Param(0.45, positive, "positive (metres; where a request looks along its z axis)"),
        "start_direction": Param([0.0, 0.5, 0.85], nonzero_vector, "three numbers, not all zero", read_only=True),
        "motion_delay": Param(0.0, lambda v: 0 <= v <= 60, "between 0 and 60 seconds",
                              "s the arm stands still after a request before it moves (as one that plans first)",
                              read_only=True),
        "pose_rate": Param(0.0, lambda v: 0 <= v <= 1000, "between 0 and 1000 Hz",
                           "camera/pose on the arm's own tick at this rate; 0: one pose with each image, same stamp",
                           read_only=True),
    }

    def __init__(self, **kwargs) -> None:
        super().__init__("sim_arm", with_depth=True, **kwargs)
        self.T_world_centred = resting_pose(self.model, self.rng)
        self.joints_pub = self.create_publisher(JointState, "joint_states", COMMAND)
        # The simulator's truth, for demos and benchmarks: object name and its own frame in world.
        self.truth_pub = self.create_publisher(String, "~/ground_truth", COMMAND)
        self.get_logger().info(f"simulated arm with {self.model.name!r} on the table")
        self.start()

    def _reachable_goal(self, scene, T: np.ndarray) -> tuple[list[np.ndarray] | None, np.ndarray]:
        """Collision-free joint waypoints to T, else to the nearest pose looking at the same point
        that the arm can reach and get to."""
        look = float(self.param("look_distance"))
        target = T[:3, 3] + look * T[:3, 2]
        d0 = -T[:3, 2]
        dirs = view_sphere_for_count(642).directions
        dirs = dirs[dirs[:, 2] > 0.05]
        goals = [T] + [camera_pose(target, d, look) for d in dirs[np.argsort(-(dirs @ d0))]]  # nearest first
        for T_goal in goals:  # about 3 ms per IK attempt
            q = scene.solve_ik(T_goal)
            if q is None:
                continue
            path = scene.plan_path(scene.q, q)
            if path is not None:
                return path, T_goal
        return None, T

    def run(self) -> None:
        """Move towards the latest reachable request and render at the node's rate."""
        from .scene import SimScene  # pybullet belongs to this thread

        scene = SimScene(self.model, self.T_world_centred, self.camera,
                         tuple(self.param("base_xy")), float(self.param("noise")),
                         self.rng)
        try:
            start = np.asarray(self.param("start_direction"), float)
            path, _ = self._reachable_goal(scene, camera_pose(
                self.T_world_centred[:3, 3], start / np.linalg.norm(start),
                float(self.param("look_distance"))))
            waypoints: list[np.ndarray] = []
            if path is not None:  # the episode starts there: no need to drive
                scene.q = path[-1]
                scene.set_joints(scene.q)
            image_period = 1.0 / float(self.param("rate"))
            pose_rate = float(self.param("pose_rate"))
            # With a pose rate of its own the arm ticks at that rate and renders at the image rate.
            period = 1.0 / pose_rate if pose_rate > 0 else image_period
            delay = float(self.param("motion_delay"))
            names = [f"joint_{i + 1}" for i in range(6)]
            truth = own_from_centred(self.T_world_centred, self.model.centre)
            moves_at = next_image = time.monotonic()
            while self.running:
                t0 = time.monotonic()
                request = self.take_request()
                if request is not None:
                    path, T_goal = self._reachable_goal(scene, request)
                    if path is None:
                        self.get_logger().warn("next_view is out of reach and no reachable pose is near: staying")
                    else:
                        if not np.allclose(T_goal, request):
                            self.get_logger().info("next_view out of reach: moving to the nearest reachable pose")
                        waypoints, moves_at = path, t0 + delay
                if waypoints and t0 >= moves_at:
                    step = float(self.param("joint_speed")) * period
                    delta = waypoints[0] - scene.q
                    scene.q = scene.q + min(1.0, step / max(np.abs(delta).max(), 1e-9)) * delta
                    scene.set_joints(scene.q)
                    if np.abs(waypoints[0] - scene.q).max() < 1e-9:
                        waypoints.pop(0)
                T_world_cam = scene.camera_pose()
                if pose_rate > 0:
                    self.publish_pose(T_world_cam)
                if pose_rate > 0 and t0 < next_image - 0.5 * period:  # not yet time for an image
                    self.wait(period - (time.monotonic() - t0))
                    continue
                next_image = max(next_image + image_period, t0)
                frame = scene.render(T_world_cam)
                stamp = self.publish_frame(frame.rgb, None if pose_rate > 0 else frame.T_world_cam, frame.depth)
                if pose_rate > 0:
                    # The render held up this loop's pose tick; a real arm's pose stream runs on
                    # while its camera exposes. The arm has not moved since t0: that pose, now.
                    self.publish_pose(T_world_cam)
                js = JointState(name=names, position=[float(v) for v in scene.q])
                js.header.stamp = stamp
                self.joints_pub.publish(js)
                self.truth_pub.publish(String(data=json.dumps(
                    {"object": self.model.name, "T_world_obj": truth.tolist(),
                     "segmentation_iou": segmentation_iou(frame)})))
                self.wait(period - (time.monotonic() - t0))
        finally:
            scene.close()


def main(args: list[str] | None = None) -> NoReturn:
    """Console entry point (`fd-sim-arm`, `ros2 run fd_active_recog sim_arm`)."""
    node_process_main(SimArmNode, args)
