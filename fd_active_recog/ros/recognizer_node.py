"""Recognizer node: pairs camera images with camera poses, runs active-recognition episodes on
`~/recognize` (std_srvs/Trigger) and asks for next views on `next_view`."""

from __future__ import annotations

import json
import math
import threading
import time
import traceback
from collections import deque
from copy import copy
from dataclasses import replace
from pathlib import Path
from typing import NoReturn

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from ..active.engine import Engine, result_document
from ..active.nbv import ONLINE_PLANNERS, PlannerKind
from ..active.stop_reasons import StopReason
from ..config import non_negative, positive
from ..errors import ConfigError, FdError
from ..io.pose_pairing import (
    PAIR_TOLERANCE_S,
    PAIR_WINDOW_S,
    SETTLE_ANGULAR_SPEED_DEG,
    SETTLE_SPEED,
    SETTLE_TIME_S,
    PoseHistory,
    Stillness,
    same_view,
)
from ..objects.models import OnMissing, rebuild_models
from ..pipeline import ActiveParams, make_engine
from ..silhouette.database import load_database
from . import tf_support
from .conversions import (
    array_to_image,
    camera_info_to_intrinsics,
    compressed_to_array,
    depth_to_metres,
    image_to_array,
    pose_stamped,
    pose_to_matrix,
    stamp_ns,
)
from .heap import trim_heap
from .node_main import ComputeGate, Param, checked_parameter, declare_checked, node_process_main
from .qos import COMMAND, OVERRIDABLE, RESULT, SENSOR
from .recognize_action import RecognizeActionServer, recognize_action_type


class EpisodeError(Exception):
    """An episode could not go on (no data in time, bad data); the message says why."""


class ViewNotTakenError(EpisodeError):
    """The camera did not take the requested view: it never started to move, or came back to a view
    already taken."""


# Requests in a row that the arm may refuse before the episode ends with the views it has.
MAX_REFUSALS = 3
# Seconds of camera poses kept: far more than pairing (pair_window) and stillness (settle_time) need.
POSE_MEMORY_NS = 10 * 10**9


def _never() -> bool:
    return False


class ShutdownError(EpisodeError):
    """The node is shutting down: the episode stops where it is."""


def optional_number(v) -> bool:
    """True for a finite number or None (a parameter left unset)."""
    return v is None or (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v))


# The reachability limits a node parameter may set (active.reachability in the params file).
REACHABILITY_PARAMETERS = {
    "elevation_min_deg": "lowest camera elevation above the table plane the arm reaches (degrees)",
    "elevation_max_deg": "highest camera elevation the arm reaches (degrees)",
    "azimuth_min_deg": "azimuth interval the arm reaches, from (degrees)",
    "azimuth_max_deg": "azimuth interval the arm reaches, to (degrees)",
    "distance": "camera distance from the object centre it requests (metres)",
}

PARAMETERS = {
    "database": Param("", description="database file from fd-active-recog build-db"),
    "params_file": Param("", description="active-recognition parameter YAML (config/active.yaml)"),
    "planner": Param(str(PlannerKind.NBV), lambda v: v in ONLINE_PLANNERS, "one of " + ", ".join(ONLINE_PLANNERS)),
    "seed": Param(0, lambda v: v >= 0, "an integer >= 0"),
    "world_frame": Param("world", bool, "a frame name"),
    "image_timeout": Param(5.0, positive, "positive (seconds)", "s to wait for the first (image, pose) pair"),
    "move_timeout": Param(20.0, positive, "positive (seconds)", "s to wait for the camera to arrive at a new view"),
    # An arm that plans before it moves (MoveIt: 0.3-2 s) stands still at first: until the camera
    # has left the last view, or stands at the request, no image counts as the new view.
    "motion_start_timeout": Param(5.0, positive, "positive (seconds)",
                                  "s for the camera to start moving after next_view; then the request counts "
                                  "as refused (out of the arm's reach)"),
    "settle_time": Param(SETTLE_TIME_S, non_negative, ">= 0 (seconds)",
                         "s the camera must have been still before an image counts as a view"),
    # Strict limits: 0 would mean the camera is never still.
    "settle_speed": Param(SETTLE_SPEED, positive, "positive (m/s)", "camera speed below which it is still"),
    "settle_angular_speed_deg": Param(SETTLE_ANGULAR_SPEED_DEG, positive, "positive (deg/s)",
                                      "camera turn rate below which it is still"),
    "pair_tolerance": Param(PAIR_TOLERANCE_S, non_negative, ">= 0 (seconds)", "s between image and pose stamps"),
    # An image with no pose of its stamp takes the pose interpolated between the poses around it.
    "pair_window": Param(PAIR_WINDOW_S, non_negative, ">= 0 (seconds)",
                         "s the poses around an image's stamp may lie from it"),
    "refine_pose": Param(True),
    # Unset (the default): the params_file's values. Set, they override it for the next episode.
    "max_views": Param(None, lambda v: v is None or (isinstance(v, int) and not isinstance(v, bool) and v >= 1),
                       "a whole number >= 1, or unset", "views per episode at most; unset: the params_file's "
                                                         "active.max_views"),
    **{f"reachability.{name}": Param(None, optional_number, "a number, or unset",
                                     f"{what}; unset: the params_file's active.reachability.{name}")
       for name, what in REACHABILITY_PARAMETERS.items()},
    # One image stream: subscribing to both would make drivers with image_transport plugins
    # compress every frame.
    "camera_pose_source": Param("topic", lambda v: v in ("topic", "tf"), "topic or tf",
                                "camera/pose (PoseStamped), or TF: world_frame <- the image's frame_id at its stamp "
                                "(needs tf2_ros)", read_only=True),
    "object_frame": Param("recognized_object", description="TF frame the recognised object is broadcast as, where "
                                                           "tf2_ros is installed; empty: none"),
    "image_transport": Param("raw", lambda v: v in ("raw", "compressed"), "raw or compressed",
                             "camera/image_raw, or its /compressed stream", read_only=True),
    "rectified": Param(False, description="the images are rectified (image_rect): use camera_info's P, "
                                          "no distortion"),
    # Reliable sensor subscriptions: nothing lost from a reliable source such as `bag play`,
    # where best effort drops large images over loopback DDS under load; then only reliable
    # publishers match.
    "reliable": Param(False, description="reliable sensor subscriptions (lossless from a reliable source; "
                                         "then only reliable publishers match)", read_only=True),
    "use_depth": Param(True, description="subscribe to camera/depth/image_raw (registered to the image: same size "
                                         "and stamp) and use it when the database holds depth signatures",
                       read_only=True),
    "class_model": Param("", description="model folder from fd-active-recog classes build: ~/recognize also "
                                         "answers the class of the last view's silhouette; without a database, "
                                         "each episode is over class hypotheses (the class cue alone)"),
    "class_fit": Param(True, description="fit each class's mesh in pose and camera (about 0.5 s a class query); "
                                         "false: verify at the training grid's templates only (about 30 ms)"),
    "depth_timeout": Param(0.5, non_negative, ">= 0 (seconds)",
                           "s to wait for the depth image of a view's image before going on without it"),
}


def _mtime(path: str) -> float | None:
    p = Path(path)
    return p.stat().st_mtime if p.exists() else None


class RecognizerNode(Node):
    """Thin adapter: messages in, Engine calls, messages and a JSON answer out."""

    def __init__(self, **kwargs) -> None:
        super().__init__("recognizer", **kwargs)
        declare_checked(self, PARAMETERS)
        sensors = MutuallyExclusiveCallbackGroup()
        # Reentrant: a second trigger must run (and be refused) while an episode holds the first.
        service = ReentrantCallbackGroup()
        self._lock = threading.Lock()
        self._new_frame = threading.Condition(self._lock)
        # Arrival is judged on the steady clock (ROS time may be simulated, and bags keep their
        # stamps), pairing and stillness on the header stamps.
        self._images: deque = deque(maxlen=60)  # (stamp, steady arrival ns, message)
        # The last POSE_MEMORY_S of poses, whatever the rate: bounded memory that fills in seconds.
        self._poses = PoseHistory(max_poses=20000, max_age_ns=POSE_MEMORY_NS)
        self._pose_arrivals: deque = deque(maxlen=20000)  # (steady arrival ns, stamp, T)
        self._pose_count = 0  # poses received in all
        self._last_pose_frame: str | None = None
        self._stopping = threading.Event()
        self._camera_info: CameraInfo | None = None
        sensor_qos = COMMAND if bool(self._param("reliable")) else SENSOR
        sensor = {"callback_group": sensors, **OVERRIDABLE}
        if self._param("image_transport") == "compressed":
            # image_transport's convention: the compressed stream lives under the (remapped) image topic.
            self.create_subscription(CompressedImage, self.resolve_topic_name("camera/image_raw") + "/compressed",
                                     self._on_image, copy(sensor_qos), **sensor)
        else:
            self.create_subscription(Image, "camera/image_raw", self._on_image, copy(sensor_qos), **sensor)
        self.create_subscription(CameraInfo, "camera/camera_info", self._on_info, copy(sensor_qos), **sensor)
        self._depths: deque = deque(maxlen=60)  # (stamp, message) of registered depth images
        self._depth_warned: set[str] = set()
        if bool(self._param("use_depth")):
            self.create_subscription(Image, "camera/depth/image_raw", self._on_depth, copy(sensor_qos), **sensor)
        # Camera poses from the topic (the default, and what bags hold) or from TF.
        self._tf_poses = None
        self._tf_pending: deque = deque(maxlen=60)  # (stamp msg, frame_id) of images TF could not place yet
        if self._param("camera_pose_source") == "tf":
            if not tf_support.available():
                raise ConfigError("camera_pose_source 'tf' needs tf2_ros, which this installation lacks (a ROS "
                                  "install has it); the camera/pose topic works without it")
            self._tf_poses = tf_support.TfPoses(self)
        else:
            self.create_subscription(PoseStamped, "camera/pose", self._on_pose, copy(sensor_qos), **sensor)
        self._tf_broadcaster = tf_support.TfBroadcaster(self) if tf_support.available() else None
        self.next_view_pub = self.create_publisher(PoseStamped, "next_view", copy(COMMAND), **OVERRIDABLE)
        # The result is latched: a late subscriber still gets the last episode's answer.
        self.object_pose_pub = self.create_publisher(PoseStamped, "~/object_pose", copy(RESULT), **OVERRIDABLE)
        self.hypotheses_pub = self.create_publisher(MarkerArray, "~/hypotheses", copy(COMMAND), **OVERRIDABLE)
        # Reliable: matches best-effort viewers too, and large images arrive whole.
        self.debug_pub = self.create_publisher(Image, "~/debug_image", copy(COMMAND), **OVERRIDABLE)
        self.steps_pub = self.create_publisher(String, "~/steps", copy(COMMAND), **OVERRIDABLE)
        self.create_service(Trigger, "~/recognize", self._on_recognize, callback_group=service)
        self._episode = threading.Lock()
        self._cancelled = _never
        self._compute = ComputeGate()
        self.spin_gate = self._compute.open  # spin_node holds its executor while a view is computed
        # The typed action beside the Trigger service, where its interface package is installed.
        action = recognize_action_type()
        self._action = None if action is None else RecognizeActionServer(
            self, action, self._episode_document, lambda: self._episode.acquire(blocking=False),
            self._episode.release, self._episode.locked, self._wake, self._result_pose, callback_group=service)
        if action is None:
            self.get_logger().info("fd_active_recog_interfaces is not installed: ~/recognize_episode (the typed "
                                   "action) is not served, ~/recognize is")
        self._engine: Engine | None = None
        self._engine_key: tuple | None = None
        self._classes = None  # (path, mtime, ClassRecognizer)
        # Load the database now, so the first trigger does not spend seconds on it while frames
        # go by; a bad or missing database is reported here and again on every trigger.
        try:
            if self._param("database") or self._param("class_model"):
                self._get_engine()
        except (FdError, OSError, ValueError) as exc:
            self.get_logger().error(f"not ready for an episode: {exc}")
        self.get_logger().info("ready: call ~/recognize to run an episode")

    def _param(self, name: str):
        return checked_parameter(PARAMETERS, name, self.get_parameter(name).value)

    def request_stop(self) -> None:
        """Shutdown is coming: every wait of a running episode ends now (its service call is answered)."""
        self._stopping.set()
        self._wake()

    def _wake(self) -> None:
        """Wake the running episode's waits, to look at the stop and cancel flags now."""
        with self._lock:
            self._new_frame.notify_all()

    @property
    def episode_running(self) -> bool:
        """True while an episode (a `~/recognize` call or a `~/recognize_episode` goal) is being served."""
        return self._episode.locked()

    # -- sensor side ----------------------------------------------------------------------
    def _on_image(self, msg: Image) -> None:
        with self._lock:
            self._images.append((stamp_ns(msg.header.stamp), time.monotonic_ns(), msg))
            if self._tf_poses is not None:
                self._tf_pending.append((msg.header.stamp, msg.header.frame_id))
                self._poses_from_tf()
            self._new_frame.notify_all()

    def _on_depth(self, msg: Image) -> None:
        with self._lock:
            self._depths.append((stamp_ns(msg.header.stamp), msg))
            self._new_frame.notify_all()

    def _depth_for(self, stamp: int, camera) -> np.ndarray | None:
        """The registered depth image of the image stamped `stamp` (metres, NaN for no return),
        waiting up to `depth_timeout` for it; None, with one warning per kind of problem, when
        there is none or it cannot be used: the view then goes on with the other cues."""
        tolerance = round(float(self._param("pair_tolerance")) * 1e9)
        deadline = time.monotonic() + float(self._param("depth_timeout"))
        with self._lock:
            while True:
                match = next((m for s, m in reversed(self._depths) if abs(s - stamp) <= tolerance), None)
                if match is not None or self._stopping.is_set() or time.monotonic() >= deadline:
                    break
                self._new_frame.wait(max(deadline - time.monotonic(), 0.0))
        problem = None
        depth = None
        if match is None:
            problem = "no depth image with the image's stamp on camera/depth/image_raw"
        else:
            try:
                depth = depth_to_metres(match)
                mismatch = camera.size_mismatch(depth.shape)
                if mismatch:
                    depth, problem = None, f"depth {mismatch} (it must be registered to the image)"
            except FdError as exc:
                problem = str(exc)
        if problem and problem not in self._depth_warned:
            self._depth_warned.add(problem)
            self.get_logger().warn(f"{problem}: views go on without depth")
        return depth

    def _poses_from_tf(self) -> None:
        """Camera poses from TF for the images that have none yet (called with the lock held)."""
        world = str(self._param("world_frame"))
        left = deque(maxlen=self._tf_pending.maxlen)
        for stamp, frame_id in self._tf_pending:
            T = self._tf_poses.lookup(world, frame_id, stamp)
            if T is None:
                left.append((stamp, frame_id))
            else:
                self._add_pose(stamp_ns(stamp), T)
        self._tf_pending = left

    def _add_pose(self, stamp: int, T: np.ndarray) -> None:
        now = time.monotonic_ns()
        self._poses.add(stamp, T)
        self._pose_arrivals.append((now, stamp, T))
        while self._pose_arrivals[0][0] < now - POSE_MEMORY_NS:
            self._pose_arrivals.popleft()
        self._pose_count += 1

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            T = pose_to_matrix(msg.pose)
        except ValueError as exc:
            self.get_logger().warn(f"ignoring camera pose: {exc}", throttle_duration_sec=5.0)
            return
        frame = msg.header.frame_id
        if frame != self._last_pose_frame:  # judged once per frame name, not at the pose rate
            self._last_pose_frame = frame
            world = str(self._param("world_frame"))
            if frame and frame.lstrip("/") != world:
                self.get_logger().warn(f"camera poses arrive in frame {frame!r}, not world_frame {world!r}: "
                                       f"they are taken as poses in {world!r}", once=True)
        with self._lock:
            self._add_pose(stamp_ns(msg.header.stamp), T)
            self._new_frame.notify_all()

    def _on_info(self, msg: CameraInfo) -> None:
        with self._lock:
            self._camera_info = msg

    def _configure_pairing(self) -> None:
        """Parameters may change between views: each wait pairs with the current ones."""
        h = self._poses
        h.tolerance_ns = int(self._param("pair_tolerance") * 1e9)
        h.window_ns = int(self._param("pair_window") * 1e9)
        h.stillness = Stillness(float(self._param("settle_time")), float(self._param("settle_speed")),
                                float(self._param("settle_angular_speed_deg")))

    def _wait_for_view(self, after_ns: int, timeout: float, left: np.ndarray | None = None,
                       requested: np.ndarray | None = None,
                       taken: list[np.ndarray] = ()) -> tuple[int, Image, np.ndarray, int]:
        """(stamp, image, T_world_cam, steady arrival) of the first image that arrived after `after_ns`
        (steady clock) while the camera stood still (`settle_time` at low speed).

        With `left` (the pose of the last view) the camera must first have started to move: left
        that pose, or reached `requested`; images from before that are not the new view. A camera
        that has not moved within `motion_start_timeout` raises ViewNotTakenError, as does one that
        comes to rest at a view in `taken`: the same view never counts twice.
        """
        start = time.monotonic()
        deadline = start + timeout
        motion_deadline = start + float(self._param("motion_start_timeout"))
        moved_at: int | None = None if left is not None else after_ns  # steady ns since which it may count
        rejected: set[int] = set()  # arrival times of images taken while the camera moved
        scanned = 0  # poses looked at for the start of motion (the log only grows at its end)
        with self._lock:
            self._configure_pairing()
            h = self._poses
            while True:
                if self._stopping.is_set():
                    raise ShutdownError("the node is shutting down")
                if self._cancelled():
                    raise EpisodeError("the recognize_episode goal was cancelled")
                if self._tf_poses is not None and self._tf_pending:
                    self._poses_from_tf()  # TF may have caught up with images that arrived first
                if moved_at is None:
                    fresh = self._pose_count - scanned
                    scanned = self._pose_count
                    log = self._pose_arrivals
                    for arrived, _stamp, T in (log[i] for i in range(max(len(log) - fresh, 0), len(log))):
                        if arrived > after_ns and (
                                not same_view(T, left) or (requested is not None and same_view(T, requested))):
                            moved_at = arrived
                            break
                found = None
                if moved_at is not None and self._camera_info is not None:
                    newest = h.stamps[-1] if h.stamps else None
                    for stamp, arrived, img in self._images:
                        if arrived <= max(after_ns, moved_at) or arrived in rejected:
                            continue
                        T = h.pose_at(stamp)
                        if T is None:
                            continue
                        if h.still_at(stamp):
                            found = (stamp, img, T, arrived)
                            break
                        if newest is not None and newest >= stamp:  # later poses cannot change this verdict
                            rejected.add(arrived)
                if found is not None:
                    if any(same_view(found[2], T) for T in taken):
                        raise ViewNotTakenError("the camera came to rest at a view already taken")
                    return found
                now = time.monotonic()
                if moved_at is None and now >= motion_deadline:
                    raise ViewNotTakenError(
                        f"the camera did not start moving within {motion_deadline - start:.1f} s of next_view")
                if now >= deadline:
                    newer = [x for x in self._images if x[1] > after_ns]
                    if newer and self._camera_info is None:
                        raise EpisodeError(f"no camera_info received on camera/camera_info within {timeout:.1f} s")
                    if newer:
                        raise EpisodeError(
                            f"no image from a still camera on camera/image_raw + camera/pose within {timeout:.1f} s "
                            f"({len(newer)} images since, {len(self._poses)} poses buffered)")
                    raise EpisodeError(
                        f"no image with a matching camera pose on camera/image_raw + camera/pose within "
                        f"{timeout:.1f} s (images buffered: {len(self._images)}, poses: {len(self._poses)})")
                self._new_frame.wait(min(deadline, motion_deadline if moved_at is None else deadline) - now)

    # -- episode ----------------------------------------------------------------------------
    def _get_engine(self) -> Engine:
        path = str(self._param("database"))
        class_path = str(self._param("class_model"))
        if not path and not class_path:
            raise EpisodeError("parameter 'database' is not set (nor 'class_model', for class episodes)")
        params_file = str(self._param("params_file")) or None
        planner = str(self._param("planner"))
        max_views = self._param("max_views")
        reach = {name: float(v) for name in REACHABILITY_PARAMETERS
                 if (v := self._param(f"reachability.{name}")) is not None}
        # Without a database, an episode is over class hypotheses: the class cue alone (method C).
        source = (path, _mtime(path)) if path else ("class", self._class_key())
        key = (source, params_file, planner, int(self._param("seed")), bool(self._param("refine_pose")), max_views,
               tuple(sorted(reach.items())))
        if self._engine is None or key != self._engine_key:
            params = ActiveParams.from_file(params_file)
            try:
                if reach:
                    params = replace(params, reachability=replace(params.reachability, **reach))
                if max_views is not None:
                    params = replace(params, max_views=int(max_views))
            except ConfigError as exc:
                raise ConfigError(f"node parameters: {exc}") from None
            if path:
                db = load_database(path)
                models = None
                if bool(self._param("refine_pose")):
                    models = rebuild_models(db.manifest, OnMissing.WARN, self.get_logger().warn,
                                            "the final pose of that object is not refined")
                self._engine = make_engine(db, params, planner, int(self._param("seed")), models)
            else:
                from ..classes.cue import ClassCue

                cue = ClassCue(self._class_recognizer(), segmentation=params.recognizer.segmentation)
                cue.silhouettes  # noqa: B018 - the prior's assets load now: missing ones fail here, not mid-episode
                self._engine = Engine(cue.catalogue(), [cue], params, planner, int(self._param("seed")))
            self._engine_key = key
        return self._engine

    def _class_key(self) -> tuple:
        path = str(self._param("class_model"))
        return path, _mtime(path), bool(self._param("class_fit"))

    def _class_recognizer(self):
        """The ClassRecognizer of `class_model` (loaded again when the folder or `class_fit` changes)."""
        from ..classes.fitting import FitParams
        from ..classes.recognizer import ClassRecognizer, ClassRecognizerParams
        from ..classes.training import load_class_model

        key = self._class_key()
        if self._classes is None or self._classes[0] != key:
            self._classes = (key, ClassRecognizer(load_class_model(key[0]),
                                                  ClassRecognizerParams(fit=FitParams(enabled=key[2]))))
        return self._classes[1]

    def _classify(self, engine: Engine) -> dict:
        """`class` and `classes`: of the episode's class hypotheses when the episode was over classes,
        else of the last view's silhouette (method C), or `class_error`."""
        from ..classes.cue import class_posterior

        if engine.cues[0].name == "class":
            hyps = engine.tracker.hypotheses
            best = hyps[0] if hyps else None
            recognizer = engine.cues[0].recognizer
            shape = None if best is None else dict(recognizer.gallery[best.object_index].shape)
            return {"class": None if best is None else best.object, "classes": class_posterior(hyps),
                    "class_shape": shape,
                    "class_pose": None if best is None else {k: best.latent[k] for k in ("motion", "phase")}}
        try:
            recognizer = self._class_recognizer()
            masks = [proposal.mask for _, proposal in engine.seen if proposal.mask is not None]
            if not masks:
                raise FdError("no view gave a silhouette")
            result = recognizer.recognize_mask(masks[-1])
        except (FdError, OSError) as exc:
            self.get_logger().error(f"class recognition failed: {exc}")
            return {"class": None, "classes": [], "class_error": str(exc)}
        top = result.classes[0]["class"] if result.classes else None
        out = {"class": top, "classes": result.classes, "class_shape": result.shape, "class_pose": result.pose}
        if result.fit_error:
            out["class_fit_error"] = result.fit_error  # answered from the grid's templates only
        return out

    def _on_recognize(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if not self._episode.acquire(blocking=False):
            response.success = False
            response.message = json.dumps({"success": False,
                                           "error": "an episode is already running; wait for its answer"})
            return response
        try:
            doc = self._episode_document()
        finally:
            self._episode.release()
        response.success = bool(doc["success"])
        response.message = json.dumps(doc)
        return response

    def _episode_document(self, on_step=None, cancelled=None) -> dict:
        """The JSON answer of one episode, failures included (the caller holds the episode lock)."""
        try:
            return self._run_episode(on_step, cancelled)
        except (EpisodeError, FdError, ValueError) as exc:
            self.get_logger().error(f"recognition failed: {exc}")
            return {"success": False, "error": str(exc)}
        except Exception as exc:  # noqa: BLE001 - a bug must fail this episode, not the node
            self.get_logger().error(f"recognition failed on an internal error:\n{traceback.format_exc()}")
            return {"success": False, "error": f"internal error: {type(exc).__name__}: {exc}"}
        finally:
            self._cancelled = _never
            # Between episodes, not in one: a node that runs for days keeps its memory flat.
            trimmed_ms = trim_heap()
            if trimmed_ms is not None:
                self.get_logger().debug(f"freed heap returned to the system in {trimmed_ms:.1f} ms")

    def _run_episode(self, on_step=None, cancelled=None) -> dict:
        t0 = time.perf_counter()
        self._cancelled = cancelled or _never
        engine = self._get_engine()
        engine.reset()
        world = str(self._param("world_frame"))
        wants_depth = bool(self._param("use_depth")) and any(c.name == "depth" for c in engine.cues)
        stamp, img_msg, T, arrived = self._wait_for_view(time.monotonic_ns(), float(self._param("image_timeout")))
        confirmed = time.monotonic_ns()
        views = []
        warned = False
        stop_reason = None  # the engine's, unless the arm ends the episode
        while True:
            with self._lock:
                info = self._camera_info
            if info is None:
                raise EpisodeError("no camera_info received on camera/camera_info")
            camera = camera_info_to_intrinsics(info, bool(self._param("rectified")))
            image = compressed_to_array(img_msg) if isinstance(img_msg, CompressedImage) else image_to_array(img_msg)
            mismatch = camera.size_mismatch(image.shape)
            if mismatch:
                raise EpisodeError(mismatch)
            depth = self._depth_for(stamp, camera) if wants_depth else None
            with self._compute.held():
                step = engine.observe(image, camera, T, depth=depth)
                nxt = engine.next_view()
            if on_step is not None:
                on_step(step)
            view = {"stamp_ns": stamp, "camera_pose": {"matrix": T.tolist()}, "flags": step.flags}
            if wants_depth:
                view["depth"] = depth is not None
            views.append(view)
            if nxt is None:
                self._publish_step(step, image, img_msg, stamp)
                break
            if not warned and self.next_view_pub.get_subscription_count() == 0:
                warned = True
                self.get_logger().warn("next_view has no subscriber: is the arm driver running (and its topic "
                                       "remapped to this one)?")
            # The arm waits on this request: send it before the step record and the pictures.
            self.next_view_pub.publish(pose_stamped(nxt, world, self.get_clock().now().to_msg()))
            requested_at = time.monotonic_ns()
            view["next_view_latency_ms"] = (requested_at - arrived) / 1e6  # image in -> request out
            # Of that, the wait for the poses that showed the camera still at the image's stamp.
            view["pose_wait_ms"] = (confirmed - arrived) / 1e6
            self._publish_step(step, image, img_msg, stamp)
            self.get_logger().info(f"step {step.index}: {len(step.classes)} classes left, next view requested")
            taken = [np.asarray(v["camera_pose"]["matrix"]) for v in views]
            for refusals in range(1, MAX_REFUSALS + 1):
                try:
                    stamp, img_msg, T, arrived = self._wait_for_view(
                        requested_at, float(self._param("move_timeout")), T, nxt, taken)
                    confirmed = time.monotonic_ns()
                    break
                except ViewNotTakenError as exc:
                    # The same view never counts twice: that direction is out of the arm's reach.
                    with self._compute.held():
                        nxt = engine.refuse_request() if refusals < MAX_REFUSALS else None
                    self.get_logger().warn(f"next view not taken ({exc}): "
                                           + ("requesting another" if nxt is not None else "the episode ends"))
                    if nxt is None:
                        stop_reason = engine.stop_reason or StopReason.NO_REACHABLE_VIEW
                        break
                    self.next_view_pub.publish(pose_stamped(nxt, world, self.get_clock().now().to_msg()))
                    requested_at = time.monotonic_ns()
            if nxt is None:
                break
        result = engine.result()
        doc = result_document(result, views, time.perf_counter() - t0, stop_reason)
        if str(self._param("class_model")):
            doc.update(self._classify(engine))
        if result.T_world_obj is not None:
            # Stamped with the last view's image: the answer describes the scene at that instant.
            self.object_pose_pub.publish(pose_stamped(result.T_world_obj, world, img_msg.header.stamp))
            frame = str(self._param("object_frame"))
            if self._tf_broadcaster is not None and frame:
                self._tf_broadcaster.send(result.T_world_obj, world, frame, img_msg.header.stamp)
        self.get_logger().info(f"episode done: {doc['object']} ({doc['stop_reason']}, {len(views)} views)")
        return doc

    def _result_pose(self, doc: dict) -> PoseStamped:
        """An answer's object pose as a PoseStamped in world_frame, stamped with its last view's image."""
        stamp = doc["views"][-1]["stamp_ns"]
        return pose_stamped(np.asarray(doc["object_pose"]["matrix"], float), str(self._param("world_frame")),
                            TimeMsg(sec=stamp // 10**9, nanosec=stamp % 10**9))

    def _publish_step(self, step, image: np.ndarray, img_msg: Image, stamp: int) -> None:
        # The image stamp lets offline replay of a bag pick exactly the views this episode used.
        self.steps_pub.publish(String(data=json.dumps({**step.to_json(), "stamp_ns": stamp})))
        engine = self._engine
        # Each step's markers replace the last step's: fewer hypotheses leave no stale labels.
        world = str(self._param("world_frame"))
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = world
        markers = MarkerArray(markers=[clear])
        for i, h in enumerate(engine.tracker.hypotheses[:10]):
            m = Marker()
            m.header.frame_id = world
            m.header.stamp = img_msg.header.stamp
            m.ns, m.id, m.type, m.action = "hypotheses", i, Marker.TEXT_VIEW_FACING, Marker.ADD
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in h.centre_world)
            m.pose.position.z += 0.05 * (i + 1)
            m.scale.z = 0.02
            m.color.r, m.color.g, m.color.b, m.color.a = 1.0, 1.0 - min(i / 10, 1.0), 0.2, 1.0
            m.text = f"{h.object} {h.cost:.1f}"
            markers.markers.append(m)
        self.hypotheses_pub.publish(markers)
        if self.debug_pub.get_subscription_count() > 0:
            self.debug_pub.publish(debug_overlay(image, engine, img_msg))


def debug_overlay(image: np.ndarray, engine: Engine, img_msg: Image) -> Image:
    """The camera image with the extracted contour (green) and the best hypothesis' silhouette
    re-projected from its pose (red, when the meshes are at hand)."""
    import cv2

    from ..geometry.frames import invert_transform, make_transform
    from ..objects.render import render_model_silhouette

    canvas = np.ascontiguousarray(image if image.ndim == 3 else np.dstack([image] * 3))
    if not engine.seen:
        return array_to_image(canvas, "rgb8", img_msg.header.frame_id, img_msg.header.stamp)
    view, proposal = engine.seen[-1]
    masks = [(proposal.mask, (0, 255, 0))]
    best = engine.tracker.hypotheses[0] if engine.tracker.hypotheses else None
    m = engine.models[best.object_index] if best is not None and engine.models is not None else None
    if m is not None:
        T_cam = invert_transform(view.T_world_cam) @ make_transform(best.R_world_obj, best.centre_world)
        masks.append((render_model_silhouette(m.vertices, m.faces, T_cam, view.camera), (255, 0, 0)))
    for mask, colour in masks:
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if contours:  # the object's outline only: the largest outer contour, as the recognizer uses
            cv2.drawContours(canvas, [max(contours, key=cv2.contourArea)], -1, colour, 2)
    return array_to_image(canvas, "rgb8", img_msg.header.frame_id, img_msg.header.stamp)


def main(args: list[str] | None = None) -> NoReturn:
    """Console entry point (`fd-recognizer`, `ros2 run fd_active_recog recognizer`)."""
    node_process_main(RecognizerNode, args)
