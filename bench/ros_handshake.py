"""ROS benchmark: one recognizer process against an arm driver that plans before it moves.

The virtual camera stands in for a real cell's driver: after each `next_view` it stays still for
`--motion-delay` s, moves smoothly for `--move-time` s, streams images at `--rate` Hz and its pose
at `--pose-rate` Hz on its own tick. One recognizer process serves `--episodes` `~/recognize` calls
in a row. Prints, per episode, the answer, the views and any view counted twice; then success,
the image -> `next_view` latency (median, p95) with both streams arriving meanwhile, and the
recognizer's resident memory after episode 10 and after the last one.

    .venv/bin/python bench/ros_handshake.py [--episodes 100] [--motion-delay 1.5] [--pose-rate 30]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from common import latency_summary, rss_mb  # noqa: E402

from fd_active_recog.io.pose_pairing import same_view  # noqa: E402
from fd_active_recog.paths import cache_dir, default_config_path  # noqa: E402
from fd_active_recog.ros.node_main import child_ros_env, stop_node_processes  # noqa: E402
from fd_active_recog.silhouette.database import load_or_build  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--object", default="duck")
    ap.add_argument("--motion-delay", type=float, default=1.5)
    ap.add_argument("--move-time", type=float, default=0.8)
    ap.add_argument("--rate", type=float, default=30.0, help="image rate, Hz")
    ap.add_argument("--pose-rate", type=float, default=30.0, help="pose rate on the driver's own tick, Hz")
    args = ap.parse_args()

    import rclpy
    from std_srvs.srv import Trigger

    config = default_config_path()
    db_path = cache_dir() / f"{config.stem}_320.npz"
    load_or_build(config, db_path, progress=False)
    domain = 150 + os.getpid() % 50
    env = child_ros_env(domain)
    exe = Path(sys.executable).parent
    with tempfile.TemporaryDirectory() as tmp:
        logs = [open(Path(tmp) / f"{n}.log", "w") for n in ("camera", "recognizer")]  # noqa: SIM115
        camera = subprocess.Popen(
            [str(exe / "fd-virtual-camera"), "--ros-args", "-p", f"config:={config}", "-p", f"object:={args.object}",
             "-p", f"rate:={args.rate}", "-p", f"pose_rate:={args.pose_rate}",
             "-p", f"motion_delay:={args.motion_delay}", "-p", f"move_time:={args.move_time}", "-p", "reliable:=true"],
            env=env, stdout=logs[0], stderr=subprocess.STDOUT, start_new_session=True)
        recognizer = subprocess.Popen(
            [str(exe / "fd-recognizer"), "--ros-args", "-p", f"database:={db_path}", "-p", "reliable:=true"],
            env=env, stdout=logs[1], stderr=subprocess.STDOUT, start_new_session=True)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node("fd_handshake_bench", context=ctx)
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        results, memory = [], []
        try:
            client = node.create_client(Trigger, "/recognizer/recognize")
            if not client.wait_for_service(timeout_sec=60):
                raise RuntimeError("the recognizer did not come up within 60 s")
            time.sleep(2.0)
            for k in range(args.episodes):
                future = client.call_async(Trigger.Request())
                deadline = time.monotonic() + 120
                while not future.done() and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.05)
                doc = json.loads(future.result().message) if future.done() else {"error": "no answer in 120 s"}
                views = [np.asarray(v["camera_pose"]["matrix"]) for v in doc.get("views", [])]
                repeated = sum(same_view(a, b) for a, b in itertools.combinations(views, 2))
                line = {"episode": k, "object": doc.get("object"), "correct": doc.get("object") == args.object,
                        "success": doc.get("success"), "views": len(views), "repeated_views": repeated,
                        "stop_reason": doc.get("stop_reason"), "error": doc.get("error"),
                        "next_view_latency_ms": [v["next_view_latency_ms"] for v in doc.get("views", [])
                                                 if "next_view_latency_ms" in v],
                        "pose_wait_ms": [v["pose_wait_ms"] for v in doc.get("views", []) if "pose_wait_ms" in v],
                        "step_timings_ms": doc.get("timings_ms", {}).get("steps", []),
                        "episode_ms": doc.get("timings_ms", {}).get("episode"), "rss_mb": rss_mb(recognizer.pid)}
                results.append(line)
                memory.append(line["rss_mb"])
                print(json.dumps(line), flush=True)
        finally:
            node.destroy_node()
            rclpy.shutdown(context=ctx)
            stop_node_processes([camera, recognizer])
    tenth = memory[min(9, len(memory) - 1)] if memory else float("nan")
    print(json.dumps({
        "episodes": len(results),
        "motion_delay_s": args.motion_delay, "image_rate_hz": args.rate, "pose_rate_hz": args.pose_rate,
        "object_rate": float(np.mean([r["correct"] for r in results])),
        "success_rate": float(np.mean([bool(r["success"]) and r["correct"] for r in results])),
        "episodes_with_a_repeated_view": int(sum(r["repeated_views"] > 0 for r in results)),
        "mean_views": float(np.mean([r["views"] for r in results])),
        "mean_episode_s": float(np.mean([r["episode_ms"] or 0 for r in results]) / 1e3),
        **latency_summary(results),
        "rss_mb_after_episode_10": tenth, "rss_mb_at_end": memory[-1] if memory else None,
        "rss_growth_mb_10_to_end": (memory[-1] - tenth) if memory else None,
    }))


if __name__ == "__main__":
    main()
