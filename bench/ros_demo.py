"""ROS benchmark (issue 4): the demo loop over random placements of the default objects.

Each placement starts the simulated arm and the recognizer as separate processes, calls
`~/recognize` once and judges the answer against the simulator's truth. Prints success, views,
episode time, image-to-`next_view` latency and the segmentation IoU against simulator masks.
With `--one-recognizer` one recognizer process serves every placement (a new arm each time, as
a cell that changes parts) and its resident memory is printed after each episode, with the
growth from episode 10 to the last.

    .venv/bin/python bench/ros_demo.py [--placements 50] [--seed 0] [--one-recognizer]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from common import latency_summary, rss_mb  # noqa: E402

from fd_active_recog.objects.models import load_objects_config  # noqa: E402
from fd_active_recog.paths import cache_dir, default_config_path  # noqa: E402
from fd_active_recog.ros.demo import run_demo, start_recognizer  # noqa: E402
from fd_active_recog.ros.node_main import stop_node_processes  # noqa: E402
from fd_active_recog.silhouette.database import load_or_build  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--placements", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--planner", default="nbv")
    ap.add_argument("--motion-delay", type=float, default=0.0, help="s the arm stands still after each request")
    ap.add_argument("--pose-rate", type=float, default=0.0, help="Hz of the arm's own pose stream (0: with images)")
    ap.add_argument("--one-recognizer", action="store_true",
                    help="one recognizer process for all placements; print its resident memory")
    args = ap.parse_args()
    arm = {"motion_delay": args.motion_delay, "pose_rate": args.pose_rate}
    config = default_config_path()
    db_path = cache_dir() / f"{config.stem}_320.npz"
    load_or_build(config, db_path, progress=False)
    names = [m.name for m in load_objects_config(config)[0]]
    rng = np.random.default_rng(args.seed)
    results = []
    recognizer = start_recognizer(db_path, args.planner, args.seed) if args.one_recognizer else None
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for k in range(args.placements):
                if recognizer is not None and recognizer.poll() is not None:
                    raise SystemExit(f"the recognizer exited with {recognizer.returncode} before placement {k}")
                obj = names[int(rng.integers(len(names)))]
                seed = int(rng.integers(1 << 16))
                v = run_demo(db_path, config, obj, seed, args.planner, Path(tmp) / f"{k}.png", arm, recognizer)
                if recognizer is not None:
                    if recognizer.poll() is not None:
                        raise SystemExit(f"the recognizer exited with {recognizer.returncode} after placement {k}")
                    v["recognizer_rss_mb"] = rss_mb(recognizer.pid)
                results.append(v)
                print(json.dumps(v), flush=True)
    finally:
        if recognizer is not None:
            stop_node_processes([recognizer])
    seg = [v["segmentation_iou"] for v in results if v["segmentation_iou"] is not None]
    summary = {
        "placements": len(results),
        "object_rate": float(np.mean([v["correct"] for v in results])),
        "success_rate": float(np.mean([bool(v["success"]) and v["correct"] for v in results])),
        "mean_views": float(np.mean([v["views"] for v in results])),
        "placements_with_a_repeated_view": int(sum(v["repeated_views"] > 0 for v in results)),
        "views_set_aside": int(sum(v["views_set_aside"] for v in results)),
        "mean_episode_s": float(np.mean([v["episode_ms"] or 0 for v in results]) / 1e3),
        **latency_summary(results),
        "segmentation_iou_median": float(np.median(seg)) if seg else None,
        "median_rotation_error_deg": float(np.median([v["rotation_error_deg"] for v in results
                                                      if "rotation_error_deg" in v])),
        "median_position_error_m": float(np.median([v["position_error_m"] for v in results
                                                    if "position_error_m" in v])),
    }
    rss = [v["recognizer_rss_mb"] for v in results if "recognizer_rss_mb" in v]
    if len(rss) >= 10:
        # Episode 10 on: the caches (database, meshes, planner tables) are warm by then.
        summary.update(rss_mb_after_episode_10=rss[9], rss_mb_at_end=rss[-1],
                       rss_growth_mb_10_to_end=rss[-1] - rss[9], rss_mb_max=max(rss))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
