"""Paper B reproduced: surface-normal descriptors on depth views of five primitives, side by side
with PCL 1.13 (bench/pcl_reference.py) on the same clouds and normals.

Prints, in one run:
1. agreement with PCL: per descriptor, the median Pearson correlation of our histograms with
   PCL's (per point for the local ones), and the time ratio ours / PCL;
2. accuracy per descriptor x distance, model-vs-model (test views = model views) and
   model-vs-test (other viewpoints, in-plane rotation, off-axis translation, scale 0.9-1.1,
   depth noise), for ours and, model-vs-test, for PCL's histograms of the same views;
3. descriptor time against the number of points (300-1100 and 5000), ours and PCL's;
4. matching time of one view against the model database.

    .venv/bin/python bench/depth_descriptors.py [--model-views 42] [--test-views 42] [--quick] [--descriptors D ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from fd_active_recog.depth.cloud import CloudSettings, estimate_normals, oriented_cloud  # noqa: E402
from fd_active_recog.depth.descriptors import DescribeParams, Descriptor, describe, view_signatures  # noqa: E402
from fd_active_recog.depth.distances import Distance, class_distance  # noqa: E402
from fd_active_recog.geometry.camera import intrinsics_for_fov  # noqa: E402
from fd_active_recog.geometry.frames import look_at_rotation, make_transform  # noqa: E402
from fd_active_recog.geometry.viewsphere import view_sphere_for_count  # noqa: E402
from fd_active_recog.objects.models import load_objects_config  # noqa: E402
from fd_active_recog.objects.render import rasterize_depth  # noqa: E402
from fd_active_recog.paths import default_config_path  # noqa: E402

PRIMITIVES = ("cone", "cube", "cylinder", "triangular_prism", "sphere")
DESCRIPTORS = [d.value for d in Descriptor]
DISTANCES = [d.value for d in Distance]
CAMERA = intrinsics_for_fov(640, 480, 58.0)


def view_points(model, direction: np.ndarray, distance: float, roll: float = 0.0, offset=(0.0, 0.0),
                scale: float = 1.0, noise: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """Camera-frame points of the model seen from `direction` (object frame), with the test transforms."""
    R_obj_cam = look_at_rotation(-direction[None])[0]
    c, s = np.cos(roll), np.sin(roll)
    R_roll = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    T = make_transform(R_roll @ R_obj_cam.T, [offset[0], offset[1], distance])
    V = (scale * model.vertices) @ T[:3, :3].T + T[:3, 3]
    depth = rasterize_depth(V, model.faces, CAMERA)
    if noise > 0 and rng is not None:
        depth = np.where(depth > 0, depth + rng.normal(0, noise, depth.shape), 0).astype(np.float32)
    from fd_active_recog.depth.cloud import back_project

    return back_project(depth, CAMERA)


def clouds(models, directions, rng, test: bool, noise: float, settings: CloudSettings) -> list:
    """Oriented clouds of every model from every direction (test views transformed)."""
    out = []
    for m in models:
        for d in directions:
            kw = {}
            if test:
                kw = dict(roll=rng.uniform(0, 2 * np.pi), offset=tuple(rng.uniform(-0.05, 0.05, 2)),
                          scale=rng.uniform(0.9, 1.1), noise=noise, rng=rng)
            pts = view_points(m, d, 0.5, **kw)
            out.append(oriented_cloud(pts, settings))
    return out


def signatures(cloud, descriptor, feature_leaves, pcl=None):
    """View signatures from ours, or from PCL's histograms of the same points and normals."""
    params = DescribeParams.for_cloud(cloud, feature_leaves)
    if pcl is None:
        return view_signatures(cloud, descriptor, params)
    h = pcl_histograms(pcl, cloud, descriptor, params)["histograms"]
    if Descriptor(descriptor).is_local:
        ok = np.isfinite(h).all(axis=1)
        return h[ok].mean(axis=0)[None]
    return h


def pcl_histograms(pcl, cloud, descriptor, params, repeat=1):
    kw = {}
    if descriptor == "cvfh":
        kw = dict(cluster_tolerance=params.cvfh.cluster_tolerance, radius_normals=params.cvfh.radius_normals)
    return pcl(cloud.points, cloud.normals, descriptor, feature_radius=params.feature_radius,
               curvature=cloud.curvature, repeat=repeat, **kw)


def accuracy(model_sigs, model_of, test_sigs, test_of, kind) -> float:
    """Share of test views whose class distance (5) is smallest for their own model."""
    M = np.concatenate(model_sigs)
    rows = np.concatenate([np.full(len(s), i) for i, s in enumerate(model_sigs)])
    view_model = np.asarray(model_of)[rows]
    hits = 0
    for s, truth in zip(test_sigs, test_of, strict=True):
        d = class_distance(kind, s, M, view_model, len(PRIMITIVES))
        hits += int(np.argmin(d) == truth)
    return hits / len(test_sigs)


def pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Pearson correlation (NaN rows and constant rows give NaN)."""
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (a * b).sum(1) / np.sqrt((a * a).sum(1) * (b * b).sum(1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-views", type=int, default=42)
    ap.add_argument("--test-views", type=int, default=42)
    ap.add_argument("--noise", type=float, default=0.001, help="depth noise sigma, metres")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="12 model and 12 test views, 3 agreement views")
    ap.add_argument("--descriptors", nargs="+", default=DESCRIPTORS, choices=DESCRIPTORS,
                    help="only these descriptors (all by default)")
    args = ap.parse_args()
    descriptors = args.descriptors
    if args.quick:
        args.model_views = args.test_views = 12
    try:
        from pcl_reference import pcl_describe
        pcl_describe(np.random.default_rng(0).normal(size=(50, 3)), None, "vfh", normal_radius=1.0)
    except Exception as exc:  # noqa: BLE001 - the bench runs without PCL, and says so
        print(f"PCL reference unavailable ({exc}): PCL columns skipped")
        pcl_describe = None
    all_models, _ = load_objects_config(default_config_path())
    models = [next(m for m in all_models if m.name == n) for n in PRIMITIVES]
    rng = np.random.default_rng(args.seed)
    settings = CloudSettings()
    feature_leaves = settings.feature_radius
    model_dirs = view_sphere_for_count(args.model_views).directions
    test_dirs = rng.normal(size=(args.test_views, 3))
    test_dirs /= np.linalg.norm(test_dirs, axis=1, keepdims=True)
    t0 = time.perf_counter()
    model_clouds = clouds(models, model_dirs, rng, False, 0.0, settings)
    test_clouds = clouds(models, test_dirs, rng, True, args.noise, settings)
    model_of = np.repeat(np.arange(len(models)), len(model_dirs))
    test_of = np.repeat(np.arange(len(models)), len(test_dirs))
    print(f"{len(model_clouds)} model views, {len(test_clouds)} test views "
          f"({np.median([len(c) for c in test_clouds]):.0f} points median), {time.perf_counter() - t0:.1f} s")

    # 1. Agreement with PCL on the same points and normals.
    if pcl_describe is not None:
        print("\n## Agreement with PCL 1.13 (same points and normals; correlation median over rows, time median)")
        print("| descriptor | correlation median | p10 | rows | ours ms | PCL ms | ratio |")
        print("|---|---|---|---|---|---|---|")
        picks = test_clouds[:: max(1, len(test_clouds) // (3 if args.quick else 10))]
        for d in descriptors:
            corr, ours_ms, pcl_ms = [], [], []
            for c in picks:
                params = DescribeParams.for_cloud(c, feature_leaves)
                t = time.perf_counter()
                mine = describe(c, d, params)
                ours_ms.append((time.perf_counter() - t) * 1e3)
                ref = pcl_histograms(pcl_describe, c, d, params, repeat=3)
                pcl_ms.append(ref["timings_ms"]["descriptor"])
                h = ref["histograms"]
                if len(h) == len(mine):
                    r = pearson(mine, h)
                    corr.extend(r[np.isfinite(r)].tolist())
                else:
                    corr.append(np.nan)
            corr = np.asarray(corr)
            ours, ref_ms = np.median(ours_ms), np.median(pcl_ms)
            print(f"| {d} | {np.nanmedian(corr):.4f} | {np.nanpercentile(corr, 10):.4f} | {len(corr)} | "
                  f"{ours:.2f} | {ref_ms:.2f} | {ours / ref_ms:.2f} |")
        n_ms, pn_ms = [], []
        for c in picks:
            t = time.perf_counter()
            estimate_normals(c.points, settings.normal_radius * c.leaf)
            n_ms.append((time.perf_counter() - t) * 1e3)
            pn_ms.append(pcl_describe(c.points, None, "normals", normal_radius=settings.normal_radius * c.leaf,
                                      repeat=3)["timings_ms"]["normals"])
        print(f"| normals | - | - | - | {np.median(n_ms):.2f} | {np.median(pn_ms):.2f} | "
              f"{np.median(n_ms) / np.median(pn_ms):.2f} |")

    # 2. Accuracy tables.
    print("\n## Accuracy (%), class distance (5) with the symmetric distance (6)")
    print("| descriptor | distance | model-vs-model | model-vs-test | PCL model-vs-test |")
    print("|---|---|---|---|---|")
    for d in descriptors:
        ms = [signatures(c, d, feature_leaves) for c in model_clouds]
        ts = [signatures(c, d, feature_leaves) for c in test_clouds]
        if pcl_describe is not None:
            pms = [signatures(c, d, feature_leaves, pcl_describe) for c in model_clouds]
            pts = [signatures(c, d, feature_leaves, pcl_describe) for c in test_clouds]
        for k in DISTANCES:
            mm = accuracy(ms, model_of, ms, model_of, k)
            mt = accuracy(ms, model_of, ts, test_of, k)
            pm = accuracy(pms, model_of, pts, test_of, k) if pcl_describe is not None else float("nan")
            print(f"| {d} | {k} | {100 * mm:.1f} | {100 * mt:.1f} | {100 * pm:.1f} |")

    # 3. Descriptor time against points.
    print("\n## Descriptor time (ms) against points (sphere and cube views, voxel leaf chosen for the count)")
    print("| points | " + " | ".join(f"{d} ours | {d} PCL" for d in descriptors) + " |")
    print("|---|" + "---|---|" * len(descriptors))
    for target in (300, 500, 700, 900, 1100, 5000):
        pts = view_points(models[4], np.array([0.3, 0.4, 0.87]), 0.5)
        lo, hi = 1e-4, 0.1
        for _ in range(30):  # bisect the leaf for the point count
            leaf = np.sqrt(lo * hi)
            from fd_active_recog.depth.cloud import voxel_downsample

            n = len(voxel_downsample(pts, leaf))
            lo, hi = (leaf, hi) if n > target else (lo, leaf)
        reduced = voxel_downsample(pts, leaf)
        normals, curv = estimate_normals(reduced, 3 * leaf)
        ok = np.isfinite(normals).all(axis=1)
        from fd_active_recog.depth.cloud import OrientedCloud

        c = OrientedCloud(reduced[ok], normals[ok], curv[ok], leaf)
        cells = []
        for d in descriptors:
            if d == "pfh" and target > 1100:
                cells += ["-", "-"]
                continue
            params = DescribeParams.for_cloud(c, feature_leaves)
            times = []
            for _ in range(3):
                t = time.perf_counter()
                describe(c, d, params)
                times.append((time.perf_counter() - t) * 1e3)
            cells.append(f"{np.median(times):.2f}")
            cells.append(f"{pcl_histograms(pcl_describe, c, d, params, 3)['timings_ms']['descriptor']:.2f}"
                         if pcl_describe is not None else "-")
        print(f"| {len(c)} | " + " | ".join(cells) + " |")

    # 4. Matching time.
    print("\n## Matching one view against the model database (ms, ours; symmetric distance, class distance (5))")
    for d in descriptors:
        ms = [signatures(c, d, feature_leaves) for c in model_clouds]
        M = np.concatenate(ms)
        rows = np.concatenate([np.full(len(s), i) for i, s in enumerate(ms)])
        s = signatures(test_clouds[0], d, feature_leaves)
        cells = []
        for k in DISTANCES:
            t = time.perf_counter()
            for _ in range(20):
                class_distance(k, s, M, model_of[rows], len(PRIMITIVES))
            cells.append(f"{k} {(time.perf_counter() - t) / 20 * 1e3:.3f}")
        print(f"- {d} ({len(M)} model signatures): " + ", ".join(cells))


if __name__ == "__main__":
    main()
