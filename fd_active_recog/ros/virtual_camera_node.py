"""Virtual camera node: a rendered camera around one known object, driven by `next_view`.

It stands for a camera on an arm without the arm: requests outside the reachable set go to the
nearest reachable viewpoint (as an arm that stops short), and every frame carries the pose it
was really taken from. Publishes `camera/image_raw`, `camera/camera_info`, `camera/pose` with
one stamp per frame, at a fixed rate.
"""

from __future__ import annotations

import time

import numpy as np

from ..active.episodes import Truth, VirtualCamera
from ..active.nbv import Reachability, camera_pose
from ..config import nonzero_vector, positive
from ..geometry.frames import make_transform, random_rotation
from ..geometry.viewsphere import view_sphere_for_count
from .camera_source import CameraSourceNode
from .node_main import Param, spin_node


class VirtualCameraNode(CameraSourceNode):
    """Renders the object from the current camera pose and moves on request."""

    EXTRA_PARAMETERS = {
        "encoding": Param("rgb8", lambda v: v in ("rgb8", "bgr8"), "rgb8 or bgr8 (the rendered colour image)"),
        "distance": Param(0.45, lambda v: positive(v) and v < 100, "a positive distance in metres"),
        "start_direction": Param([0.5, 0.3, 0.8], nonzero_vector, "three numbers, not all zero"),
        "elevation_min_deg": Param(10.0, lambda v: -90 <= v <= 90, "between -90 and 90 degrees"),
        "elevation_max_deg": Param(85.0, lambda v: -90 <= v <= 90, "between -90 and 90 degrees"),
    }

    def __init__(self, **kwargs) -> None:
        super().__init__("virtual_camera", with_depth=False, **kwargs)
        self.truth = Truth(self.model, make_transform(random_rotation(self.rng), np.zeros(3)))
        self.reach = Reachability(
            elevation_min_deg=float(self.param("elevation_min_deg")),
            elevation_max_deg=float(self.param("elevation_max_deg")),
            distance=float(self.param("distance")),
        )
        start = np.asarray(self.param("start_direction"), float)
        self.pose = camera_pose(np.zeros(3), start / np.linalg.norm(start), self.reach.distance)
        self.get_logger().info(f"virtual camera around {self.model.name!r}")
        self.start()

    def run(self) -> None:
        """Render from the latest requested pose at the node's rate."""
        # OpenGL contexts belong to one thread: all rendering happens here.
        vcam = VirtualCamera(self.truth, self.camera, self.reach, self.rng, float(self.param("noise")),
                             view_sphere_for_count(1280).directions)
        period = 1.0 / float(self.param("rate"))
        encoding = str(self.param("encoding"))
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
