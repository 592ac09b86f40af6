"""Method C's training at the paper's sizes: N shape classes x M poses x K cameras, plus R perturbations.

Writes a gallery of N human phenotypes (macro modifiers drawn uniformly in [0.05, 0.95] from the
seed) and trains a class model with the given sizes, as `classes build` does, then prints the
time of each stage, the peak memory and the model's size on disk. Paper C: N = 50, R = 250,
M = 50, K = 50 (125,000 silhouettes), D = 12,000, 30 trees of depth 30.

    .venv/bin/python bench/class_training.py [--classes 50 --poses 50 --cameras 50 --perturbations 250
                                              --features 12000 --trees 30 --depth 30]
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from fd_active_recog.classes.macro import MODIFIERS
from fd_active_recog.classes.priors import human_family
from fd_active_recog.classes.training import ClassTrainingParams, GalleryClass, train_class_model


def gallery(count: int, seed: int) -> list[GalleryClass]:
    """`count` phenotypes with every macro modifier drawn uniformly in [0.05, 0.95]."""
    rng = np.random.default_rng(seed)
    fam = human_family()
    return [GalleryClass(f"p{k:02d}", fam.validate({m: float(rng.uniform(0.05, 0.95)) for m in MODIFIERS}))
            for k in range(count)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--classes", type=int, default=50)
    ap.add_argument("--poses", type=int, default=50)
    ap.add_argument("--cameras", type=int, default=50)
    ap.add_argument("--perturbations", type=int, default=250)
    ap.add_argument("--features", type=int, default=12000)
    ap.add_argument("--trees", type=int, default=30)
    ap.add_argument("--depth", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    params = ClassTrainingParams(poses=args.poses, cameras=args.cameras, perturbations=args.perturbations,
                                 features=args.features, trees=args.trees, depth=args.depth, seed=args.seed)
    classes = gallery(args.classes, args.seed)
    t0 = time.perf_counter()
    model = train_class_model("human", human_family, classes, params, progress=True)
    seconds = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        model.save(Path(tmp) / "model")
        size_mb = sum(p.stat().st_size for p in (Path(tmp) / "model").iterdir()) / 1e6
    # The parent holds the features; the forests grow in forked workers.
    peak_mb = max(resource.getrusage(who).ru_maxrss for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)) / 1e3
    print(json.dumps({"classes": args.classes, "training_silhouettes": model.manifest["training_silhouettes"],
                      "synthesis_s": model.manifest["synthesis_seconds"], "total_s": round(seconds, 1),
                      "forests_s": round(seconds - model.manifest["synthesis_seconds"], 1),
                      "peak_rss_mb_one_process": round(peak_mb), "model_mb": round(size_mb, 1), **vars(args)}))


if __name__ == "__main__":
    main()
