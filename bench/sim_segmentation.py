"""Segmentation in the simulated cell: IoU of the extracted silhouette against pybullet's mask.

Each default object rests on the table at a random yaw; the camera looks at it from random
directions (elevation 10-85 degrees, distance 0.35-0.6 m) with the arm at its ready pose, so
the table edge, the void beyond it and the arm can all be in view. No ROS is involved.

    .venv/bin/python bench/sim_segmentation.py [--views 6] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fd_active_recog.active.nbv import camera_pose  # noqa: E402
from fd_active_recog.geometry.camera import intrinsics_for_fov  # noqa: E402
from fd_active_recog.objects.models import load_objects_config  # noqa: E402
from fd_active_recog.objects.render import silhouette_iou  # noqa: E402
from fd_active_recog.silhouette.contour import extract_contour  # noqa: E402
from fd_active_recog.sim.arm_driver_node import resting_pose  # noqa: E402
from fd_active_recog.sim.scene import SimScene  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=6, help="views per object")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    models, _ = load_objects_config(ROOT / "config" / "objects.yaml")
    camera = intrinsics_for_fov(640, 480, 60)
    rng = np.random.default_rng(args.seed)
    ious = []
    for model in models:
        T = resting_pose(model, rng)
        scene = SimScene(model, T, camera, rng=rng)
        for _ in range(args.views):
            el, az = np.radians(rng.uniform(10, 85)), rng.uniform(-np.pi, np.pi)
            d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            frame = scene.render(camera_pose(T[:3, 3], d, rng.uniform(0.35, 0.6)))
            if frame.object_mask.sum() < 400:
                continue  # the object is (nearly) out of view
            contour = extract_contour(frame.rgb)
            filled = np.zeros(frame.rgb.shape[:2], np.uint8)
            if contour.polygon is not None:
                cv2.fillPoly(filled, [np.round(contour.polygon).astype(np.int32)], 1)
            truth, est = frame.object_mask.astype(bool), filled.astype(bool)
            ious.append(float(silhouette_iou(truth, est)))
        scene.close()
    v = np.array(ious)
    print(json.dumps({"views": len(v), "iou_median": round(float(np.median(v)), 4),
                      "iou_p10": round(float(np.percentile(v, 10)), 4), "below_0.9": int((v < 0.9).sum()),
                      "below_0.8": int((v < 0.8).sum())}))


if __name__ == "__main__":
    main()
