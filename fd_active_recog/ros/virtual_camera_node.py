"""Virtual camera node: a rendered camera around one known object, driven by `next_view`.

It stands for a camera on an arm without the arm: requests outside the reachable set go to the
nearest reachable viewpoint (as an arm that stops short), and every frame carries the pose it
was really taken from. Publishes `camera/image_raw`, `camera/camera_info`, `camera/pose` with
one stamp per frame, at a fixed rate.

It can also behave as a real arm driver does, to test the recognizer's handshake: stay still for
`motion_delay` seconds after a request (an arm that plans first), then move smoothly for
`move_time` seconds, and publish its pose at `pose_rate` Hz stamped on its own tick rather than
with each image.
"""

from __future__ import annotations

import threading
import time
from typing import NoReturn

import numpy as np

from ..active.episodes import Truth, VirtualCamera, nearest_reachable
from ..active.nbv import Reachability, camera_pose
from ..config import nonzero_vector, positive
from ..geometry.frames import make_transform, random_rotation
from ..geometry.viewsphere import view_sphere_for_count
from ..io.pose_pairing import interpolate_pose
from .camera_source import CameraSourceNode
from .node_main import Param, node_process_main


class VirtualCameraNode(CameraSourceNode):
    """Renders the object from the current camera pose and moves on request."""

    EXTRA_PARAMETERS = {
        "encoding": Param("rgb8", lambda v: v in ("rgb8", "bgr8"), "rgb8 or bgr8 (the rendered colour image)",
                          read_only=True),
        "distance": Param(0.45, lambda v: positive(v) and v < 100, "a positive distance in metres", read_only=True),
        "start_direction": Param([0.5, 0.3, 0.8], nonzero_vector, "three numbers, not all zero", read_only=True),
        "elevation_min_deg": Param(10.0, lambda v: -90 <= v <= 90, "between -90 and 90 degrees", read_only=True),
        "elevation_max_deg": Param(85.0, lambda v: -90 <= v <= 90, "between -90 and 90 degrees", read_only=True),
        "motion_delay": Param(0.0, lambda v: 0 <= v <= 60, "between 0 and 60 seconds",
                              "s of standing still after a request before moving", read_only=True),
        "move_time": Param(0.0, lambda v: 0 <= v <= 60, "between 0 and 60 seconds",
                           "s a move takes (0: the camera jumps to the request)", read_only=True),
        "pose_rate": Param(0.0, lambda v: 0 <= v <= 1000, "between 0 and 1000 Hz",
                           "camera/pose on its own tick at this rate; 0: one pose with each image, same stamp",
                           read_only=True),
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
        self.directions = view_sphere_for_count(1280).directions
        T_start = camera_pose(np.zeros(3), start / np.linalg.norm(start), self.reach.distance)
        self.motion = Motion(self.clamp(T_start), float(self.param("motion_delay")), float(self.param("move_time")))
        rate = float(self.param("pose_rate"))
        self._pose_timer = self.create_timer(1.0 / rate, self._publish_pose) if rate > 0 else None
        self.get_logger().info(f"virtual camera around {self.model.name!r}")
        self.start()

    def clamp(self, T_world_cam: np.ndarray) -> np.ndarray:
        """Where the camera goes for a request: the nearest reachable pose (an arm that stops short)."""
        return nearest_reachable(T_world_cam, self.truth.T_world_centred[:3, 3], self.reach, self.directions)

    def _publish_pose(self) -> None:
        self.publish_pose(self.motion.pose(time.monotonic()))

    def run(self) -> None:
        """Render from the camera's current pose at the node's rate, taking each new request."""
        # OpenGL contexts belong to one thread: all rendering happens here.
        vcam = VirtualCamera(self.truth, self.camera, self.reach, self.rng, float(self.param("noise")), self.directions)
        period = 1.0 / float(self.param("rate"))
        encoding = str(self.param("encoding"))
        while self.running:
            t0 = time.monotonic()
            request = self.take_request()
            if request is not None:
                self.motion.go(self.clamp(request), t0)
            image, T_taken = vcam.capture(self.motion.pose(t0))
            self.publish_frame(image, None if self._pose_timer is not None else T_taken, encoding=encoding)
            self.wait(period - (time.monotonic() - t0))


class Motion:
    """A camera that waits `delay` seconds after a request, then moves to it in `duration` seconds
    (smoothstep in time: it starts and stops at rest). Thread-safe."""

    def __init__(self, T_start: np.ndarray, delay: float, duration: float) -> None:
        self._lock = threading.Lock()
        self._from = self._to = T_start
        self._t0 = 0.0
        self.delay, self.duration = delay, duration

    def go(self, T_goal: np.ndarray, now: float) -> None:
        """A new request at time `now` (a newer request supersedes: the move starts where it is)."""
        with self._lock:
            here = self._at(now)
            self._from, self._to, self._t0 = here, T_goal, now + self.delay

    def pose(self, now: float) -> np.ndarray:
        """The camera pose at time `now` (monotonic seconds)."""
        with self._lock:
            return self._at(now)

    def _at(self, now: float) -> np.ndarray:
        if now <= self._t0:
            return self._from
        if self.duration <= 0 or now >= self._t0 + self.duration:
            return self._to
        x = (now - self._t0) / self.duration
        return interpolate_pose(self._from, self._to, x * x * (3.0 - 2.0 * x))


def main(args: list[str] | None = None) -> NoReturn:
    """Console entry point (`fd-virtual-camera`, `ros2 run fd_active_recog virtual_camera`)."""
    node_process_main(VirtualCameraNode, args)
