"""The one-command demo: simulated arm + recognizer as separate processes over loopback DDS, one
`~/recognize` call, the result judged against the simulator's truth, a picture of the episode."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from ..geometry.frames import rotation_angle_deg
from ..io.messages import image_to_array
from ..io.pose_pairing import same_view
from .node_main import child_ros_env, stop_node_processes


def episode_picture(images: list[np.ndarray], steps: list[dict], truth: str, answer: dict) -> np.ndarray:
    """The views side by side (contour green, best hypothesis red) with the candidates per step."""
    tiles = []
    for k, img in enumerate(images):
        tile = cv2.resize(img, (480, 360))
        classes = steps[k]["classes"] if k < len(steps) else []
        lines = [f"view {k + 1}"] + [f"{c['object']} {c['cost']:.1f}" for c in classes[:4]]
        for i, text in enumerate(lines):
            cv2.putText(tile, text, (6, 18 + 18 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    strip = np.hstack(tiles) if tiles else np.zeros((360, 480, 3), np.uint8)
    banner = np.zeros((40, strip.shape[1], 3), np.uint8)
    verdict = "RIGHT" if answer.get("object") == truth else "WRONG"
    cv2.putText(banner, f"truth {truth} -> {answer.get('object')} ({verdict}, {answer.get('stop_reason')})",
                (6, 26), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([banner, strip])


def demo_domain() -> int:
    """The ROS domain of this process's demo nodes."""
    return 100 + os.getpid() % 100


def start_recognizer(db_path: Path, planner: str, seed: int) -> subprocess.Popen:
    """The recognizer node as a process of its own in the demo's domain."""
    exe = Path(sys.executable).parent
    return subprocess.Popen([str(exe / "fd-recognizer"), "--ros-args", "-p", f"database:={db_path}",
                             "-p", f"planner:={planner}", "-p", f"seed:={seed}"],
                            env=child_ros_env(demo_domain()), start_new_session=True)


def run_demo(db_path: Path, config: Path, obj: str, seed: int, planner: str, picture: Path,
             arm_parameters: dict | None = None, recognizer: subprocess.Popen | None = None) -> dict:
    """Start the nodes, run one episode, print and return the verdict, write the picture.

    `arm_parameters` are more ROS parameters of the simulated arm (e.g. motion_delay, pose_rate).
    A `recognizer` already running (`start_recognizer`) serves the episode and is left running;
    otherwise one is started for it and stopped after it."""
    import rclpy
    from sensor_msgs.msg import Image
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from .qos import COMMAND

    domain = demo_domain()
    env = child_ros_env(domain)
    exe = Path(sys.executable).parent
    procs = [
        subprocess.Popen([str(exe / "fd-sim-arm"), "--ros-args", "-p", f"config:={config}", "-p", f"object:={obj}",
                          "-p", f"seed:={seed}",
                          *[a for k, v in (arm_parameters or {}).items() for a in ("-p", f"{k}:={v}")]],
                         env=env, start_new_session=True),
    ]
    if recognizer is None:
        procs.append(start_recognizer(db_path, planner, seed))
    ctx = rclpy.Context()
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE",) if k in env})
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("fd_demo", context=ctx)
    debug, steps, truth = [], [], []
    node.create_subscription(Image, "/recognizer/debug_image", lambda m: debug.append(image_to_array(m)), COMMAND)
    node.create_subscription(String, "/recognizer/steps", lambda m: steps.append(json.loads(m.data)), COMMAND)
    node.create_subscription(String, "/sim_arm/ground_truth", lambda m: truth.append(json.loads(m.data)), COMMAND)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        client = node.create_client(Trigger, "/recognizer/recognize")
        if not client.wait_for_service(timeout_sec=60):
            raise RuntimeError("the recognizer did not come up within 60 s")
        deadline = time.monotonic() + 60
        while not truth and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        time.sleep(1.0)  # let the debug image subscription be matched before the episode
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + 300
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.05)
        if not future.done():
            raise RuntimeError("no answer from ~/recognize within 300 s")
        answer = json.loads(future.result().message)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        stop_node_processes(procs)
    gt = truth[-1] if truth else {}
    verdict = {"truth": gt.get("object"), "recognised": answer.get("object"),
               "correct": answer.get("object") == gt.get("object"), "success": answer.get("success"),
               "stop_reason": answer.get("stop_reason"), "views": len(answer.get("views", [])),
               "error": answer.get("error")}
    if answer.get("object_pose") and gt.get("T_world_obj") and verdict["correct"]:
        T_est, T_gt = np.array(answer["object_pose"]["matrix"]), np.array(gt["T_world_obj"])
        verdict["position_error_m"] = float(np.linalg.norm(T_est[:3, 3] - T_gt[:3, 3]))
        verdict["rotation_error_deg"] = rotation_angle_deg(T_est[:3, :3], T_gt[:3, :3])
    taken = [np.asarray(v["camera_pose"]["matrix"]) for v in answer.get("views", [])]
    verdict["repeated_views"] = sum(same_view(a, b) for i, a in enumerate(taken) for b in taken[i + 1:])
    verdict["segmentation_iou"] = gt.get("segmentation_iou")
    verdict["views_set_aside"] = sum(bool(v.get("flags", {}).get("view_set_aside")) for v in answer.get("views", []))
    verdict["next_view_latency_ms"] = [v["next_view_latency_ms"] for v in answer.get("views", [])
                                       if "next_view_latency_ms" in v]
    verdict["pose_wait_ms"] = [v["pose_wait_ms"] for v in answer.get("views", []) if "pose_wait_ms" in v]
    verdict["episode_ms"] = answer.get("timings_ms", {}).get("episode")
    # Where a view's time went inside the engine (recognize, update, planning, total), per step.
    verdict["step_timings_ms"] = answer.get("timings_ms", {}).get("steps", [])
    picture.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(picture), cv2.cvtColor(episode_picture(debug, steps, gt.get("object"), answer),
                                           cv2.COLOR_RGB2BGR))
    verdict["picture"] = str(picture)
    return verdict
