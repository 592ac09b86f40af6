"""Scaling benchmark: recognition time against database size (up to 1000 objects x 320 views).

Objects are pybullet's procedurally made random_urdfs meshes (15 cm), the first M of them.
For each size, median end-to-end time with and without cluster discrimination, top-1 and
recall on test images of random objects of that database.

    .venv/bin/python bench/scaling.py [--sizes 19 100 300 1000] [--chi 0.5] [--images 100]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from common import CAMERA, table

from fd_active_recog.errors import FdError
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import build_model, load_trimesh, pybullet_data_path
from fd_active_recog.objects.scenes import SceneRenderer, random_pose
from fd_active_recog.paths import cache_dir
from fd_active_recog.silhouette.database import BuildSettings, build_database, load_database, recluster
from fd_active_recog.silhouette.recognizer import RecognizerParams, SingleViewRecognizer


def random_models(count: int):
    folder = pybullet_data_path() / "random_urdfs"
    models = []
    for p in sorted(folder.glob("*/*.obj")):
        try:
            models.append(build_model(p.stem, load_trimesh(p), str(p), size=0.15))
        except FdError as exc:  # a few of the generated meshes are broken (NaN vertices)
            print(f"skipped {p.name}: {exc}")
        if len(models) == count:
            break
    return models


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[19, 100, 300, 1000])
    ap.add_argument("--chi", type=float, default=0.5)
    ap.add_argument("--clusters", type=int, nargs="+", default=[50, 400])
    ap.add_argument("--images", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    all_models = random_models(max(args.sizes))
    rng = np.random.default_rng(args.seed)
    renderer = SceneRenderer(CAMERA)
    rows = []
    for size in args.sizes:
        models = all_models[:size]
        picks = rng.integers(0, size, args.images)
        images = []
        for i in picks:
            images.append((models[i].name, renderer.render(models[i], random_pose(rng, CAMERA), rng).image))
        path = cache_dir() / "bench" / f"random_{size}_{args.chi}.npz"
        t0 = time.perf_counter()
        settings = BuildSettings(chi=args.chi, clusters=args.clusters[0])
        built = build_database(models, view_sphere_for_count(320), settings, progress=False,
                               workers=os.cpu_count() or 1)
        build = time.perf_counter() - t0
        built.save(path)
        built = load_database(path)
        for clusters in args.clusters:
            db = built if clusters == args.clusters[0] else recluster(built, clusters)
            for use_clusters in (True, False):
                if not use_clusters and clusters != args.clusters[0]:
                    continue
                rec = SingleViewRecognizer(db, RecognizerParams(use_clusters=use_clusters))
                times, top1, recall, ident = [], 0, 0, []
                for name, image in images:
                    r = rec.recognize(image, CAMERA)
                    times.append(r.timings_ms["total"])
                    ident.append(r.timings_ms["discrimination"] + r.timings_ms["identification"])
                    top1 += bool(r.objects) and r.objects[0] == name
                    recall += name in r.objects
                rows.append({"objects": size, "db_views": len(db.view_object), "clusters": clusters if use_clusters
                             else "off", "top1": top1 / len(images), "recall": recall / len(images),
                             "search_ms_med": float(np.median(ident)), "total_ms_med": float(np.median(times)),
                             "total_ms_p95": float(np.percentile(times, 95)), "build_s": build})
                print(table(rows[-1:], list(rows[-1])), flush=True)
    print(f"\n## Recognition time against database size (320 views, chi {args.chi:.2g})")
    print(table(rows, list(rows[0])))


if __name__ == "__main__":
    main()
