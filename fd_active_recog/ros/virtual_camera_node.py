"""Virtual camera node: a rendered camera around one known object, driven by `next_view`.

It stands for a camera on an arm without the arm: requests outside the reachable set go to the
nearest reachable viewpoint (as an arm that stops short), and every frame carries the pose it
was really taken from. Publishes `camera/image_raw`, `camera/camera_info`, `camera/pose` with
one stamp per frame, at a fixed rate.
"""

from __future__ import annotations

import time

import numpy as np

from ..episodes import Truth, VirtualCamera
from ..geometry import make_transform, random_rotation
from ..nbv import Reachability, camera_pose
from ..viewsphere import view_sphere_for_count
from .camera_source import CameraSourceNode
from .node_main import spin_node


class VirtualCameraNode(CameraSourceNode):
    """Renders the object from the current camera pose and moves on request."""

    def __init__(self, **kwargs) -> None:
        super().__init__("virtual_camera", rate=10.0, noise=3.0, with_depth=False, **kwargs)
        self.declare_parameter("encoding", "rgb8")
        self.declare_parameter("distance", 0.45)
        self.declare_parameter("start_direction", [0.5, 0.3, 0.8])
        self.declare_parameter("elevation_min_deg", 10.0)
        self.declare_parameter("elevation_max_deg", 85.0)
        self.truth = Truth(self.model, make_transform(random_rotation(self.rng), np.zeros(3)))
        self.reach = Reachability(
            elevation_min_deg=float(self.get_parameter("elevation_min_deg").value),
            elevation_max_deg=float(self.get_parameter("elevation_max_deg").value),
            distance=float(self.get_parameter("distance").value),
        )
        start = np.asarray(self.get_parameter("start_direction").value, float)
        self.pose = camera_pose(np.zeros(3), start / np.linalg.norm(start), self.reach.distance)
        self.get_logger().info(f"virtual camera around {self.model.name!r}")
        self.start()

    def run(self) -> None:
        """Render from the latest requested pose at the node's rate."""
        # OpenGL contexts belong to one thread: all rendering happens here.
        vcam = VirtualCamera(self.truth, self.camera, self.reach, self.rng, float(self.get_parameter("noise").value),
                             view_sphere_for_count(1280).directions)
        period = 1.0 / float(self.get_parameter("rate").value)
        encoding = str(self.get_parameter("encoding").value)
        while self.running:
            t0 = time.monotonic()
            request = self.take_request()
            if request is not None:
                self.pose = request
            image, T_taken = vcam.capture(self.pose)
            self.publish_frame(image, T_taken, encoding=encoding)
            self.wait(period - (time.monotonic() - t0))


def main(args: list[str] | None = None) -> int:
    """Console entry point (`fd-virtual-camera`, `ros2 run fd_active_recog virtual_camera`)."""
    return spin_node(VirtualCameraNode, args)
