"""The depth cue beside the silhouettes: single-view top-1 with the silhouette alone, depth
alone and both, on the default objects and the hard set (size cue off), the time depth adds per
640x480 view (side by side with silhouette-only in one run), the pose error with and without
ICP, and active episodes with each cue.

    .venv/bin/python bench/depth_fusion.py [--views 320] [--per-object 20] [--episodes 60] [--seed 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from common import CAMERA, ROOT, render_test_set

from fd_active_recog.active.episodes import VirtualCamera, planned_episodes, run_episode, summarise_episodes
from fd_active_recog.depth.views import DepthSettings
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import load_objects_config
from fd_active_recog.paths import cache_dir
from fd_active_recog.pipeline import ActiveParams, SingleViewFusion, make_engine
from fd_active_recog.silhouette.database import BuildSettings, build_database, load_database
from fd_active_recog.silhouette.recognizer import RecognizerParams, SingleViewRecognizer

CONFIGS = {"default": ROOT / "config" / "objects.yaml", "hard": ROOT / "config" / "hard_set.yaml"}
MODES = ("silhouette", "depth", "fused")


def depth_database(config, views: int):
    """The config's database with depth, built once into the bench cache."""
    models, defaults = load_objects_config(config)
    path = cache_dir() / "bench" / f"{config.stem}_{views}_depth.npz"
    if path.is_file():
        try:
            db = load_database(path)
            if db.depth is not None and len(db.directions) == views:
                return db, models, None
        except Exception:  # noqa: BLE001 - a stale cache is rebuilt
            pass
    t0 = time.perf_counter()
    settings = BuildSettings(distance=float(defaults.get("distance", 0.5)))
    db = build_database(models, view_sphere_for_count(views), settings, progress=False, workers=2,
                        depth=DepthSettings())
    seconds = time.perf_counter() - t0
    db.save(path)
    return load_database(path), models, seconds / len(models)


def position_error_mm(pose: dict, model, truth_T_cam_centred: np.ndarray) -> float:
    """Error of the model centre's position (the own frame's origin may lie far from the mesh)."""
    T = np.asarray(pose["matrix"])
    centre = T[:3, :3] @ model.centre + T[:3, 3]
    return float(np.linalg.norm(centre - truth_T_cam_centred[:3, 3]) * 1e3)


def single_view(name, db, models, images, noise, rng) -> None:
    rec = SingleViewRecognizer(db, RecognizerParams(), models)
    fusions = {m: SingleViewFusion(db, m, rec, models) for m in MODES}
    hits = {m: 0 for m in MODES}
    ms = {m: [] for m in MODES}
    err_before, err_after = [], []
    for k, ti in enumerate(images):
        depth = ti.scene.depth.astype(np.float32)
        depth = np.where(depth > 0, depth + rng.normal(0, noise, depth.shape), np.nan).astype(np.float32)
        for m, f in fusions.items():
            t0 = time.perf_counter()
            out = f.recognize(ti.scene.image, CAMERA, None, depth)
            ms[m].append((time.perf_counter() - t0) * 1e3)
            if k < 10:
                continue  # warm-up images: untimed, unscored
            right = bool(out["objects"]) and out["objects"][0] == ti.model.name
            hits[m] += right
            if m == "fused" and right and "pose_before_icp" in out["candidates"][0]:
                c = out["candidates"][0]
                err_before.append(position_error_mm(c["pose_before_icp"], ti.model, ti.scene.T_cam_centred))
                err_after.append(position_error_mm(c["pose"], ti.model, ti.scene.T_cam_centred))
    n = len(images) - 10
    sil = np.array(ms["silhouette"][10:])
    print(f"\n## {name}: single view, {n} images ({len(db.object_names)} objects), size cue off")
    print("| cue | top-1 % | median ms | p95 ms |")
    print("|---|---|---|---|")
    for m in MODES:
        t = np.array(ms[m][10:])
        print(f"| {m} | {100 * hits[m] / n:.1f} | {np.median(t):.1f} | {np.percentile(t, 95):.1f} |")
    added = np.array(ms["fused"][10:]) - sil
    print(f"- depth adds (fused - silhouette, per image, same run): median {np.median(added):.1f} ms, "
          f"p95 {np.percentile(added, 95):.1f} ms")
    if err_after:
        print(f"- fused top-1 centre position error (mm, correct answers): median {np.median(err_before):.2f} "
              f"before ICP, {np.median(err_after):.2f} after; p90 {np.percentile(err_before, 90):.2f} / "
              f"{np.percentile(err_after, 90):.2f}")


def episodes(name, db, models, count, seed) -> None:
    print(f"\n## {name}: active episodes ({count}, nbv, seed {seed}, depth noise 1 mm)")
    print("| cue | success % | object % | mean views | median position error mm | median ADD-S mm | "
          "mean step ms |")
    print("|---|---|---|---|---|---|---|")
    for cue in MODES:
        params = ActiveParams(use_silhouette=cue != "depth", use_depth=cue != "silhouette")
        engine = make_engine(db, params, "nbv", seed, models)
        starts = engine.sphere.directions[engine.reachability.mask(engine.sphere.directions)]
        outcomes = []
        for truth, start, rng in planned_episodes(models, starts, seed, count):
            vcam = VirtualCamera(truth, CAMERA, params.reachability, rng, 3.0, engine.sphere.directions,
                                 None if cue == "silhouette" else 0.001)
            outcomes.append(run_episode(engine, vcam, start, rng))
        s = summarise_episodes(outcomes, "nbv")
        print(f"| {cue} | {100 * s['success_rate']:.1f} | {100 * s['object_rate']:.1f} | {s['mean_views']:.2f} | "
              f"{s['median_position_error_mm']:.2f} | {s['median_add_s_mm']:.2f} | {s['mean_step_ms']:.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=320)
    ap.add_argument("--per-object", type=int, default=20)
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--noise", type=float, default=0.001, help="depth noise sigma, metres")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sets", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    args = ap.parse_args()
    for name in args.sets:
        db, models, build_s = depth_database(CONFIGS[name], args.views)
        if build_s is not None:
            print(f"{name}: database with depth built at {build_s:.2f} s per object ({args.views} views)")
        images = render_test_set(models, args.per_object, args.seed)
        images = images[-10:] + images  # the first ten again, as warm-up
        single_view(name, db, models, images, args.noise, np.random.default_rng(args.seed))
        if args.episodes:
            episodes(name, db, models, args.episodes, args.seed)


if __name__ == "__main__":
    main()
