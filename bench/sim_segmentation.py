"""Segmentation in the simulated cell: IoU of the extracted silhouette against pybullet's mask.

Each default object rests on the table at a random yaw; the camera looks at it from random
directions (elevation 10-85 degrees, distance 0.35-0.6 m) with the arm at its ready pose, so
the table edge, the void beyond it and the arm can all be in view. No ROS is involved.

    .venv/bin/python bench/sim_segmentation.py [--views 6] [--seed 0]

It also runs the engine's segmentation check (active.yaml `segmentation_check`) on every view,
as a later view of an episode would meet it: against a hypothesis of the true object whose
pose carries the error one earlier view leaves (8 degrees of rotation, the centre 5 % of the
distance off along the earlier view's ray, 2 mm across it) and three of other objects at that
centre in random orientations. It prints how many views the check turns away among those whose
region is right (IoU >= 0.9) and those whose region misses (IoU < 0.8), and the IoU of the
views it keeps.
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

from types import SimpleNamespace  # noqa: E402

from scipy.spatial.transform import Rotation  # noqa: E402

from fd_active_recog.active.cue import SegmentationCheck  # noqa: E402
from fd_active_recog.active.nbv import camera_pose  # noqa: E402
from fd_active_recog.geometry.camera import intrinsics_for_fov  # noqa: E402
from fd_active_recog.objects.models import load_objects_config  # noqa: E402
from fd_active_recog.objects.render import silhouette_iou  # noqa: E402
from fd_active_recog.silhouette.contour import extract_contour  # noqa: E402
from fd_active_recog.silhouette.cue import region_agreement  # noqa: E402
from fd_active_recog.silhouette.refine import ObservedView  # noqa: E402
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
    check = SegmentationCheck()
    ious, kept, agreements = [], [], []
    hyp_rng = np.random.default_rng(args.seed + 1)  # its own stream: the views are those without the check

    def hypotheses(k: int, T_world_centred: np.ndarray, distance: float) -> list[SimpleNamespace]:
        rng = hyp_rng
        el, az = np.radians(rng.uniform(10, 85)), rng.uniform(-np.pi, np.pi)  # the earlier view
        ray = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        centre = T_world_centred[:3, 3] + ray * rng.normal(0, 0.05 * distance) + rng.normal(0, 0.002, 3)
        tilt = Rotation.from_rotvec(np.radians(8.0) * Rotation.random(random_state=rng).apply([1.0, 0, 0]))
        right = SimpleNamespace(object_index=k, R_world_obj=tilt.as_matrix() @ T_world_centred[:3, :3],
                                centre_world=centre)
        others = [SimpleNamespace(object_index=j, R_world_obj=Rotation.random(random_state=rng).as_matrix(),
                                  centre_world=centre)
                  for j in rng.choice([j for j in range(len(models)) if j != k], 3, replace=False)]
        order = rng.permutation(4)
        return [([right] + others)[i] for i in order]

    for k, model in enumerate(models):
        T = resting_pose(model, rng)
        scene = SimScene(model, T, camera, rng=rng)
        for _ in range(args.views):
            el, az = np.radians(rng.uniform(10, 85)), rng.uniform(-np.pi, np.pi)
            d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            distance = rng.uniform(0.35, 0.6)
            T_world_cam = camera_pose(T[:3, 3], d, distance)
            frame = scene.render(T_world_cam)
            if frame.object_mask.sum() < 400:
                continue  # the object is (nearly) out of view
            contour = extract_contour(frame.rgb)
            filled = np.zeros(frame.rgb.shape[:2], np.uint8)
            if contour.polygon is not None:
                cv2.fillPoly(filled, [np.round(contour.polygon).astype(np.int32)], 1)
            truth, est = frame.object_mask.astype(bool), filled.astype(bool)
            ious.append(float(silhouette_iou(truth, est)))
            if contour.region is not None and contour.region.any():
                seen = ObservedView(contour.region, camera, T_world_cam)
                hyps = hypotheses(k, T, distance)  # resting_pose gives T_world_centred
                agreement = region_agreement(seen, hyps, models, check)
                kept.append(agreement is None or agreement >= check.min_overlap)
            else:
                agreement = 0.0
                kept.append(False)  # no region: no evidence either way
            agreements.append(np.nan if agreement is None else agreement)
        scene.close()
    v, keep, a = np.array(ious), np.array(kept), np.array(agreements)
    print(json.dumps({"views": len(v), "iou_median": round(float(np.median(v)), 4),
                      "iou_p10": round(float(np.percentile(v, 10)), 4), "below_0.9": int((v < 0.9).sum()),
                      "below_0.8": int((v < 0.8).sum())}))
    print(json.dumps({"check": "segmentation_check", "turned_away_right": int((~keep & (v >= 0.9)).sum()),
                      "right": int((v >= 0.9).sum()), "turned_away_missed": int((~keep & (v < 0.8)).sum()),
                      "missed": int((v < 0.8).sum()), "kept": int(keep.sum()),
                      "kept_iou_p10": round(float(np.percentile(v[keep], 10)), 4) if keep.any() else None,
                      "kept_below_0.8": int((keep & (v < 0.8)).sum()),
                      "agreement_right_min": round(float(np.nanmin(a[v >= 0.9])), 3),
                      "agreement_right_p5": round(float(np.nanpercentile(a[v >= 0.9], 5)), 3),
                      "agreement_missed": [round(float(x), 3) for x in a[v < 0.8]],
                      "iou_missed": [round(float(x), 3) for x in v[v < 0.8]]}))


if __name__ == "__main__":
    main()
