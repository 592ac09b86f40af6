"""Single-view benchmark (issue 2): paper A's Table 1 / Table 2 layout on the default objects.

Prints, for 320 and 80 views, chi 0.05 and 0.5, with and without clustering: top-1 object
accuracy, recall of the true object in the candidate set and the set's size, the true
candidate's pose errors, times per stage, and database build time per object. Then the size
cue on objects that differ mainly in size, and the OpenCV baselines side by side.

    .venv/bin/python bench/single_view.py [--objects CONFIG] [--per-object 20] [--seed 1]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from common import (
    CAMERA,
    ROOT,
    get_database,
    in_plane_error_deg,
    render_test_set,
    reprojection_iou,
    symmetric_names,
    table,
)

from fd_active_recog.geometry.frames import rotation_angle_deg
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import load_objects_config
from fd_active_recog.silhouette.recognizer import RecognizerParams, SingleViewRecognizer

DEFAULT_OBJECTS = ROOT / "config" / "objects.yaml"


def recognize(rec: SingleViewRecognizer, ti, use_distance: bool):
    """One test image through a recognizer, with its true distance when the size cue is on."""
    return rec.recognize(ti.scene.image, CAMERA, ti.distance if use_distance else None)


def evaluate(db, images, symmetric, params: RecognizerParams, use_distance: bool = False, models=None) -> dict:
    """Accuracy and time figures of one configuration; `models` turn on the verification."""
    rec = SingleViewRecognizer(db, params, models)
    sphere = view_sphere_for_count(len(db.directions))
    top1 = recall = 0
    set_sizes, rot_err, inplane_err, scale_err, ious, view_angles = [], [], [], [], [], []
    stage_ms: dict[str, list[float]] = {}
    by_name = {ti.model.name: ti.model for ti in images}
    miss_ious: list[float] = []  # how well each wrong top-1 answer explains the true silhouette
    verified_ms: list[float] = []
    for ti in images[:10]:
        # Warm-up, untimed: a running node is past its first calls (imports, caches, allocator).
        recognize(rec, ti, use_distance)
    for ti in images:
        scene, m = ti.scene, ti.model
        r = recognize(rec, ti, use_distance)
        for k, v in r.timings_ms.items():
            stage_ms.setdefault(k, []).append(v)
        if r.verified:
            verified_ms.append(r.timings_ms["total"])
        objs = r.objects
        set_sizes.append(len(objs))
        top1 += bool(objs) and objs[0] == m.name
        if objs and objs[0] != m.name and objs[0] in by_name:
            miss_ious.append(reprojection_iou(by_name[objs[0]], r.candidates[0].T_cam_obj, scene.mask))
        cam_pos = -scene.T_cam_centred[:3, :3].T @ scene.T_cam_centred[:3, 3]
        view_angles.append(float(sphere.nearest(cam_pos)[1][0]))
        if m.name not in objs:
            continue
        recall += 1
        c = next(c for c in r.candidates if c.object == m.name)
        ious.append(reprojection_iou(m, c.T_cam_obj, scene.mask))
        scale_err.append(abs(np.linalg.norm(c.T_cam_obj[:3, 3] - c.T_cam_obj[:3, :3] @ -m.centre) / ti.distance - 1))
        if m.name not in symmetric:
            rot_err.append(rotation_angle_deg(c.T_cam_obj[:3, :3], scene.T_cam_obj[:3, :3]))
            inplane_err.append(in_plane_error_deg(c.T_cam_obj[:3, :3], scene.T_cam_obj[:3, :3]))
    n = len(images)
    med = {k: float(np.median(v)) for k, v in stage_ms.items()}
    return {
        "images": n,
        "top1": top1 / n,
        "recall": recall / n,
        "set_median": float(np.median(set_sizes)),
        "set_p95": float(np.percentile(set_sizes, 95)),
        "inplane_med_deg": float(np.median(inplane_err)) if inplane_err else None,
        "rot_med_deg": float(np.median(rot_err)) if rot_err else None,
        "scale_err_med": float(np.median(scale_err)),
        "iou_med": float(np.median(ious)),
        "iou_p10": float(np.percentile(ious, 10)),
        "view_angle_med_deg": float(np.median(view_angles)),
        "misses": len(miss_ious),
        # Misses whose wrong answer re-projects onto the true silhouette at IoU >= 0.95 (the
        # true candidates' median is about 0.96): views where the two objects look alike.
        "lookalike_misses": int(np.sum(np.array(miss_ious) >= 0.95)),
        "total_ms_med": med["total"],
        "total_ms_p95": float(np.percentile(stage_ms["total"], 95)),
        "stages_ms_med": {k: round(v, 3) for k, v in med.items()},
        "verified_share": len(verified_ms) / n,
        "verified_ms_med": float(np.median(verified_ms)) if verified_ms else None,
        "verified_ms_p95": float(np.percentile(verified_ms, 95)) if verified_ms else None,
    }


def interleaved_timing(db, images, models, use_distance: bool) -> dict:
    """End-to-end medians with and without verification, each image through both recognizers in
    turn (which goes first alternates), so that both see the same state of a shared machine."""
    plain, verified = SingleViewRecognizer(db), SingleViewRecognizer(db, models=models)
    times: dict[str, list[float]] = {"plain": [], "verify": []}
    for i, ti in enumerate(images[:10] + images):
        order = [("plain", plain), ("verify", verified)][:: 1 if i % 2 else -1]
        for name, rec in order:
            total = recognize(rec, ti, use_distance).timings_ms["total"]
            if i >= 10:  # the first ten are warm-up
                times[name].append(total)
    return {f"{k}_ms_med": float(np.median(v)) for k, v in times.items()}


def best_of_passes(db, images, use_distance: bool, passes: int = 5) -> dict:
    """Descriptor-path medians over all passes and of each image's fastest pass. Between two runs
    of one image all the others run, so every run sees the caches of a stream of new images;
    the minimum drops only the moments when other work on this shared machine held the core."""
    rec = SingleViewRecognizer(db)
    for ti in images[:10]:
        recognize(rec, ti, use_distance)
    times = np.array([[recognize(rec, ti, use_distance).timings_ms["total"] for ti in images] for _ in range(passes)])
    return {"passes": passes, "all_ms_med": float(np.median(times)), "best_ms_med": float(np.median(times.min(axis=0))),
            "best_ms_p95": float(np.percentile(times.min(axis=0), 95))}


def verification_row(name: str, verify: str, cue: str, res: dict) -> dict:
    """One row of the verification table."""
    return {"set": name, "verify": verify, "size_cue": cue, **res}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS,
                    help="objects config to measure (default: the bundled default objects)")
    ap.add_argument("--per-object", type=int, default=20, help="test images per object")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true", help="also print one JSON line with every figure")
    ap.add_argument("--views", type=int, nargs="+", default=[320, 80], help="view-sphere sizes to measure")
    ap.add_argument("--chi", type=float, nargs="+", default=[0.05, 0.5], help="reduction thresholds to measure")
    ap.add_argument("--skip-size-set", action="store_true")
    ap.add_argument("--skip-hard-set", action="store_true", help="skip config/hard_set.yaml in the verification table")
    ap.add_argument("--skip-baselines", action="store_true")
    ap.add_argument("--only-baselines", action="store_true")
    args = ap.parse_args()

    config = args.objects.resolve()
    models, _ = load_objects_config(config)
    symmetric = symmetric_names(config)
    t0 = time.perf_counter()
    images = render_test_set(models, args.per_object, args.seed)
    print(f"# {len(images)} test images of {len(models)} objects (640x480, noise sigma 3, random off-grid views), "
          f"rendered in {time.perf_counter() - t0:.1f} s")

    rows, everything = [], {}
    if args.only_baselines:
        from baselines import compare_baselines

        compare_baselines(get_database(config, 320, 0.05)[0], images, symmetric)
        return
    for views in args.views:
        for chi in args.chi:
            db, build_s = get_database(config, views, chi)
            for clusters in (True, False):
                res = evaluate(db, images, symmetric, RecognizerParams(use_clusters=clusters))
                row = {"views": views, "chi": chi, "clusters": "yes" if clusters else "no", "K": db.K,
                       "build_s_per_obj": build_s, **{k: v for k, v in res.items() if k != "stages_ms_med"}}
                rows.append(row)
                everything[f"{views}_{chi}_{clusters}"] = res
                print(f"  {views} views chi {chi} clusters {clusters}: stages (median ms) {res['stages_ms_med']}")
    print(f"\n## Single view, {'default objects' if config == DEFAULT_OBJECTS else config}")
    print(table(rows, ["views", "chi", "clusters", "K", "top1", "recall", "set_median", "set_p95",
                       "misses", "lookalike_misses", "inplane_med_deg", "rot_med_deg", "scale_err_med", "iou_med",
                       "iou_p10",
                       "view_angle_med_deg", "total_ms_med", "total_ms_p95", "build_s_per_obj"]))

    no_refine = evaluate(get_database(config, 320, 0.05)[0], images, symmetric, RecognizerParams(refine=False))
    print(f"\n320 views chi 0.05 without pose refinement: iou_med {no_refine['iou_med']:.4f} "
          f"iou_p10 {no_refine['iou_p10']:.4f} inplane_med {no_refine['inplane_med_deg']:.3f} deg "
          f"total_ms_med {no_refine['total_ms_med']:.3f}")
    everything["no_refine"] = no_refine

    # When the camera-object distance is known (an arm aimed at a known workspace point), the
    # size cue also separates look-alikes of different sizes. Verification fits the meshes of
    # an ambiguous set's leading objects to the silhouette (what `recognize` does by default).
    db320 = get_database(config, 320, 0.05)[0]
    verify_rows = [verification_row("objects", "no", "no", everything.get("320_0.05_True")
                                    or evaluate(db320, images, symmetric, RecognizerParams()))]
    for cue in (False, True):
        if cue:
            res = evaluate(db320, images, symmetric, RecognizerParams(), use_distance=True)
            everything["size_cue_default_objects"] = res
            verify_rows.append(verification_row("objects", "no", "yes", res))
        res = evaluate(db320, images, symmetric, RecognizerParams(), use_distance=cue, models=models)
        everything[f"verified_default_objects_cue_{cue}"] = res
        verify_rows.append(verification_row("objects", "yes", "yes" if cue else "no", res))
    if not args.skip_hard_set:
        hard_config = ROOT / "config" / "hard_set.yaml"
        hard_models, _ = load_objects_config(hard_config)
        hard_images = render_test_set(hard_models, args.per_object, args.seed + 2)
        hard_db, _ = get_database(hard_config, 320, 0.05)
        for cue in (False, True):
            for verified in (False, True):
                res = evaluate(hard_db, hard_images, symmetric_names(hard_config), RecognizerParams(), cue,
                               hard_models if verified else None)
                everything[f"hard_set_verify_{verified}_cue_{cue}"] = res
                verify_rows.append(verification_row("hard_set", "yes" if verified else "no", "yes" if cue else "no",
                                                    res))
    print("\n## 320 views chi 0.05: verification of ambiguous views and the size cue (--distance)")
    print(table(verify_rows, ["set", "verify", "size_cue", "images", "top1", "misses", "recall", "set_median",
                              "iou_med", "verified_share", "total_ms_med", "total_ms_p95", "verified_ms_med",
                              "verified_ms_p95"]))
    for cue in (False, True):
        t = interleaved_timing(db320, images, models, cue)
        everything[f"interleaved_timing_cue_{cue}"] = t
        print(f"end to end, the same images alternately (size cue {'on' if cue else 'off'}): median "
              f"{t['plain_ms_med']:.3f} ms without verification, {t['verify_ms_med']:.3f} ms with it")
    for cue in (False, True):
        t = best_of_passes(db320, images, cue)
        everything[f"best_of_passes_cue_{cue}"] = t
        print(f"descriptor path, {t['passes']} passes over the images (size cue {'on' if cue else 'off'}): median "
              f"{t['all_ms_med']:.3f} ms over all passes, {t['best_ms_med']:.3f} ms of each image's fastest pass "
              f"(p95 {t['best_ms_p95']:.3f} ms)")

    if not args.skip_size_set:
        size_config = ROOT / "config" / "size_set.yaml"
        size_models, _ = load_objects_config(size_config)
        size_images = render_test_set(size_models, args.per_object, args.seed + 1)
        size_db, _ = get_database(size_config, 320, 0.05)
        size_rows = []
        for use_distance in (False, True):
            res = evaluate(size_db, size_images, symmetric_names(size_config), RecognizerParams(), use_distance)
            size_rows.append({"size_cue": "yes" if use_distance else "no", **res})
            everything[f"size_cue_{use_distance}"] = res
        print(f"\n## Objects that differ mainly in size ({', '.join(m.name for m in size_models)})")
        print(table(size_rows, ["size_cue", "images", "top1", "recall", "set_median", "scale_err_med", "iou_med"]))

    if not args.skip_baselines:
        from baselines import compare_baselines

        db, _ = get_database(config, 320, 0.05)
        everything["baselines"] = compare_baselines(db, images, symmetric)
    if args.json:
        print(json.dumps(everything))


if __name__ == "__main__":
    main()
