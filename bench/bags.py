"""Bag benchmark (issue 5): record throughput, offline recognition throughput, replay timing.

    .venv/bin/python bench/bags.py [--seconds 60] [--rate 30]

Recording: a publisher sends 640x480 rgb8 images (plus poses) at --rate for --seconds over
loopback DDS (reliable QoS); the recorder's count is compared with what was sent. Offline: the
frames of a recorded virtual-camera stream are recognised one by one without DDS. Replay: the
player's lateness against the original timing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
BIN = Path(sys.executable).parent

from fd_active_recog.io.bags import bag_info, read_frames  # noqa: E402
from fd_active_recog.paths import cache_dir, default_config_path  # noqa: E402
from fd_active_recog.ros.node_main import child_ros_env  # noqa: E402
from fd_active_recog.silhouette.database import load_or_build  # noqa: E402
from fd_active_recog.silhouette.recognizer import SingleViewRecognizer  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=30.0)
    ap.add_argument("--storage", default="mcap", choices=["mcap", "sqlite3"])
    args = ap.parse_args()
    env = child_ros_env(90 + os.getpid() % 10)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "throughput"
        rec = subprocess.Popen([str(BIN / "fd-active-recog"), "bag", "record", "--out", str(bag), "--reliable",
                                "--storage", args.storage, "--topics", "camera/image_raw", "camera/pose"],
                               env=env, stdout=subprocess.PIPE, text=True)
        time.sleep(2.0)
        t0 = time.perf_counter()
        sent = subprocess.run([sys.executable, str(ROOT / "bench" / "bag_publisher.py"), str(args.rate),
                               str(args.seconds), "1.5", "--reliable"], env=env, capture_output=True, text=True,
                              check=True)
        elapsed = time.perf_counter() - t0
        rec.send_signal(2)
        rec.wait(timeout=60)
        n_sent = int(sent.stdout.strip().splitlines()[-1])
        info = bag_info(bag)
        got = info["topics"]["/camera/image_raw"]["count"]
        size = sum(f.stat().st_size for f in bag.iterdir())
        print(json.dumps({"record": {"rate_hz": args.rate, "seconds": args.seconds, "sent": n_sent, "recorded": got,
                                     "dropped": n_sent - got, "storage": args.storage,
                                     "MB_per_s": size / 1e6 / elapsed, "files": len(info["files"])}}), flush=True)

        # replay timing
        play = subprocess.run([str(BIN / "fd-active-recog"), "bag", "play", str(bag)], env=env, capture_output=True,
                              text=True, check=True)
        print(json.dumps({"replay": json.loads(play.stdout.strip().splitlines()[-1])}), flush=True)

    # offline recognition throughput on rendered frames of the default objects
    config = default_config_path()
    db = load_or_build(config, cache_dir() / f"{config.stem}_320.npz", progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        from bags_stream import write_stream  # a bag of rendered frames, no DDS

        path = Path(tmp) / "stream"
        write_stream(path, db, frames=100)
        t0 = time.perf_counter()
        frames, _ = read_frames(path)
        t_read = time.perf_counter() - t0
        rec = SingleViewRecognizer(db)
        t0 = time.perf_counter()
        for f in frames:
            rec.recognize(f.image, f.camera)
        t_rec = time.perf_counter() - t0
        print(json.dumps({"offline": {"frames": len(frames), "read_fps": len(frames) / t_read,
                                      "recognise_fps": len(frames) / t_rec,
                                      "end_to_end_fps": len(frames) / (t_read + t_rec)}}), flush=True)


if __name__ == "__main__":
    main()
