"""High-face meshes: `build-db`, `recognize` and `simulate` as a user runs them, this tree against a
baseline commit in the same run, on the same images.

The high-face sets are the held-out objects (config/heldout_set.yaml) subdivided past the
target face count, their vertices moved along the normals by scanner-like noise (0.2 % of the
longest extent, sigma), and decimated back to exactly the target with fast-simplification:
16k faces as OBJ (indexed), the same as STL (a triangle soup, three vertices of its own per
face, as STL stores meshes) and 80k faces as OBJ. The default objects and the hard set are
measured too, since a faster verification must not cost accuracy there.

    .venv/bin/python bench/high_face.py --baseline 07d17b9 --images 100

Each command runs in a subprocess with the tree's package first on sys.path; the two trees run
one after the other, never at the same time. Figures per set and tree: top-1, recall, the
median and p95 of `timings_ms.total`, the verified share and the verified views' median, the
wall time of `build-db` per object (mesh loading included), and `simulate` episodes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fd_active_recog.objects.models import load_objects_config  # noqa: E402
from fd_active_recog.paths import cache_dir  # noqa: E402

NOISE = 0.002  # of the longest extent


def scan_like(vertices: np.ndarray, faces: np.ndarray, target: int, rng: np.random.Generator):
    """(vertices, faces) of a mesh subdivided, roughened along its normals and decimated to `target` faces."""
    import fast_simplification
    import trimesh

    v, f = vertices, faces
    while len(f) < 3 * target:
        v, f = trimesh.remesh.subdivide(v, f)
    mesh = trimesh.Trimesh(v, f, process=True)
    size = float(np.ptp(mesh.vertices, axis=0).max())
    rough = mesh.vertices + mesh.vertex_normals * rng.normal(0.0, NOISE * size, (len(mesh.vertices), 1))
    return fast_simplification.simplify(rough, mesh.faces.astype(np.int32),
                                        target_reduction=1 - target / len(mesh.faces))


def make_set(target: int, suffix: str, out: Path) -> list[Path]:
    """Mesh files of the held-out objects at `target` faces (written once, then reused)."""
    import trimesh

    models, _ = load_objects_config(ROOT / "config" / "heldout_set.yaml")
    paths = [out / f"{m.name}{suffix}" for m in models]
    if all(p.is_file() for p in paths):
        return paths
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(target)
    for m, p in zip(models, paths, strict=True):
        v, f = scan_like(m.vertices, m.faces, target, rng)
        trimesh.Trimesh(v, f, process=False).export(p)
    return paths


def baseline_tree(ref: str) -> Path:
    """The package of commit `ref`, unpacked into the cache."""
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", ref], check=True, capture_output=True,
                            text=True).stdout.strip()
    tree = cache_dir() / "bench" / f"tree_{commit[:12]}"
    if not (tree / "fd_active_recog").is_dir():
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "fd_active_recog", "config"],
                                 check=True, capture_output=True).stdout
        tarfile.open(fileobj=BytesIO(archive)).extractall(tree, filter="data")
    return tree


def cli(tree: Path, *args: str) -> tuple[list[dict], float]:
    """JSON lines printed by `fd-active-recog ARGS` of the package in `tree`, and the wall time."""
    code = f"import sys; sys.path.insert(0, {str(tree)!r}); from fd_active_recog.cli import main; sys.exit(main())"
    env = {k: v for k, v in os.environ.items() if not k.startswith("_ROS_WHEELS")}
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{tree}: fd-active-recog {' '.join(args[:2])} failed:\n{done.stderr[-2000:]}")
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")], seconds


def recognition_figures(lines: list[dict], truth: list[str]) -> dict:
    """top-1, recall and timings of `recognize` lines against the true object names."""
    total = np.array([line["timings_ms"]["total"] for line in lines])
    verified = np.array([bool(line.get("verified")) for line in lines])
    return {
        "images": len(lines),
        "top1": float(np.mean([bool(x["objects"]) and x["objects"][0] == t
                               for x, t in zip(lines, truth, strict=True)])),
        "recall": float(np.mean([t in x["objects"] for x, t in zip(lines, truth, strict=True)])),
        "median_ms": float(np.median(total)),
        "p95_ms": float(np.percentile(total, 95)),
        "mean_ms": float(total.mean()),
        "verified_share": float(verified.mean()),
        "verified_median_ms": float(np.median(total[verified])) if verified.any() else None,
        "verified_max_ms": float(total[verified].max()) if verified.any() else None,
        # Stage medians of the views that were not verified: the descriptor path alone.
        "descriptor_path_ms": {stage: round(float(np.median([x["timings_ms"].get(stage, 0.0) for x, v
                                                              in zip(lines, verified, strict=True) if not v])), 3)
                               for stage in ("contour", "descriptors", "identification", "pose", "refine", "total")},
    }


def measure_set(name: str, sources: list[str], trees: dict[str, Path], images: int, seed: int, work: Path,
                params: dict[str, Path | None]) -> list[dict]:
    """build-db per tree, one render-scenes, recognize per tree (and per parameter file of this tree)."""
    work.mkdir(parents=True, exist_ok=True)
    current = trees["this tree"]
    scenes = work / f"scenes_{images}_{seed}"
    if not (scenes / "ground_truth.json").is_file():
        cli(current, "render-scenes", "--out", str(scenes), "--count", str(images), "--seed", str(seed), *sources)
    truth_doc = json.loads((scenes / "ground_truth.json").read_text())[:images]
    pictures = [str(scenes / t["image"]) for t in truth_doc]
    truth = [t["object"] for t in truth_doc]
    rows = []
    for label, tree in trees.items():
        db = work / f"{label.replace(' ', '_')}.npz"
        built, seconds = cli(tree, "build-db", "--quiet", "--out", str(db), *sources)
        per_object = seconds / len(built[0]["objects"])
        for variant, param_file in (params.items() if label == "this tree" else [("", None)]):
            extra = ["--params", str(param_file)] if param_file else []
            lines, _ = cli(tree, "recognize", "--db", str(db), "--camera-info", str(scenes / "camera_info.yaml"),
                           *extra, *pictures)
            row = {"set": name, "tree": label + (f" {variant}" if variant else ""), "build_s_per_object": per_object,
                   **recognition_figures(lines, truth)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", help="git commit to compare with (e.g. 07d17b9); none: this tree alone")
    ap.add_argument("--images", type=int, default=100, help="test images per set")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--sets", nargs="+", default=["default", "hard", "16k", "16k_stl", "80k"])
    ap.add_argument("--budgets", type=int, nargs="*", default=[],
                    help="also run this tree with recognizer.verify.max_renders set to each of these")
    ap.add_argument("--episodes", type=int, default=0, help="simulate episodes per tree on the 16k set (0: none)")
    args = ap.parse_args()

    work = cache_dir() / "bench" / "high_face"
    trees = {"this tree": ROOT}
    if args.baseline:
        trees = {"baseline": baseline_tree(args.baseline), "this tree": ROOT}
    params: dict[str, Path | None] = {"": None}
    for b in args.budgets:
        p = work / f"budget_{b}.yaml"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(f"recognizer:\n  verify:\n    max_renders: {b}\n")
        params[f"max_renders={b}"] = p
    sets = {
        "default": lambda: ["--config", str(ROOT / "config" / "objects.yaml")],
        "hard": lambda: ["--config", str(ROOT / "config" / "hard_set.yaml")],
        "16k": lambda: [str(p) for p in make_set(16384, ".obj", work / "meshes_16k")],
        "16k_stl": lambda: [str(p) for p in make_set(16384, ".stl", work / "meshes_16k_stl")],
        "80k": lambda: [str(p) for p in make_set(81920, ".obj", work / "meshes_80k")],
    }
    rows = []
    for name in args.sets:
        rows += measure_set(name, sets[name](), trees, args.images, args.seed, work / name, params)
    columns = ["set", "tree", "images", "top1", "recall", "median_ms", "p95_ms", "mean_ms", "verified_share",
               "verified_median_ms", "verified_max_ms", "build_s_per_object"]
    from common import table

    print(table(rows, columns))
    if args.episodes:
        sources = sets["16k"]()
        for label, tree in trees.items():
            db = work / "16k" / f"{label.replace(' ', '_')}.npz"
            lines, seconds = cli(tree, "simulate", "--db", str(db), "--trials", str(args.episodes), "--seed", "31337",
                                 "--json")
            episodes = [line for line in lines if "truth" in line]
            summary = lines[-1]
            wall = [e["episode_s"] for e in episodes]
            print(f"simulate, 16k set, {label}: {len(episodes)} episodes of {len(sources)} objects in {seconds:.1f} s; "
                  f"median episode {np.median(wall):.3f} s, success {summary.get('success_rate')}, "
                  f"mean views {summary.get('mean_views')}")


if __name__ == "__main__":
    main()
