"""The forests' split search, compiled against the numpy histogram search, side by side: one tree
of the similarity-aware index on the same synthetic codes (classes with their own mean code per
feature, Gaussian noise), the time of each and whether the two trees are the same.

    .venv/bin/python bench/forest_split.py [--rows 60000 --classes 50 --features 2000 --per-node 110]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fd_active_recog.classes import forest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=60000)
    ap.add_argument("--classes", type=int, default=50)
    ap.add_argument("--features", type=int, default=2000)
    ap.add_argument("--per-node", type=int, default=110, help="features drawn per node (paper size: sqrt(12,000))")
    ap.add_argument("--depth", type=int, default=30)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n, D, C = args.rows, args.features, args.classes
    y = rng.integers(0, C, n)
    means = rng.integers(30, 220, size=(C, D)).astype(np.int16)
    codes = np.clip(means[y] + rng.normal(0, 60, size=(n, D)).astype(np.int16), 0, 255).astype(np.uint8)
    dist = np.abs(rng.normal(size=(C, C)))
    dist = (dist + dist.T) / 2
    np.fill_diagonal(dist, 0)
    edges = np.tile(np.arange(255, dtype=np.float32)[None] + 0.5, (D, 1))
    params = forest.ForestParams(n_trees=1, max_depth=args.depth, max_features=args.per_node, seed=0)
    search = forest._best_splits
    # Compile first: the kernel's one-off compilation (cached on disk) is not the search's cost.
    forest._grow_tree(codes[:200], y[:200], edges, forest.gini_weights(C), params, np.random.SeedSequence(0))
    print(f"{n} rows, {C} classes, {D} features ({args.per_node} a node), depth <= {args.depth}")
    print("| index | search | seconds a tree | nodes | depth |")
    print("|---|---|---|---|---|")
    for index, Pi in (("similarity-aware", forest.similarity_weights(dist, float(np.median(dist)))),
                      ("Gini", forest.gini_weights(C))):
        trees = {}
        for method in ("compiled", "histogram"):
            forest._best_splits = lambda *a, method=method: search(*a, method=method)
            try:
                t0 = time.perf_counter()
                trees[method] = forest._grow_tree(codes, y, edges, Pi, params, np.random.SeedSequence(0))
                seconds = time.perf_counter() - t0
            finally:
                forest._best_splits = search
            t = trees[method]
            print(f"| {index} | {method} | {seconds:.2f} | {len(t['feature'])} | {int(t['depth'])} |")
        a, b = trees["compiled"], trees["histogram"]
        same = all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
        print(f"| {index} | trees identical: {same} | | | |")


if __name__ == "__main__":
    main()
