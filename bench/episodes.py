"""Active-recognition benchmark (issue 3): NBV against random and fixed-order view selection.

Runs the same episodes (same objects, orientations and start views, by seed) with each planner
on the default objects and on a hard set, and prints success, views per episode, the move
reduction of NBV against random, and planning time and its share of a step.

    .venv/bin/python bench/episodes.py [--trials 200] [--hard-trials 100] [--seed 0] [--min-views 2]

It also prints the ceiling on the move reduction: every planner sees the same first view, so
an episode that goes on past it costs at least one move whatever the planner; an oracle that
settled each of them with that one move would save 1 - multi_view_share / random moves.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

from common import CAMERA, ROOT, table

from fd_active_recog.active.episodes import VirtualCamera, planned_episodes, run_episode, summarise_episodes
from fd_active_recog.objects.models import rebuild_models
from fd_active_recog.paths import cache_dir
from fd_active_recog.pipeline import ActiveParams, make_engine
from fd_active_recog.silhouette.database import load_or_build


def run_set(config_name: str, trials: int, seed: int, min_views: int) -> list[dict]:
    config = ROOT / "config" / config_name
    db = load_or_build(config, cache_dir() / f"{config.stem}_320.npz", progress=False)
    models = rebuild_models(db.manifest)
    params = replace(ActiveParams(), min_views=min_views)
    rows = []
    for planner in ("nbv", "random", "fixed"):
        engine = make_engine(db, params, planner=planner, seed=seed, models=models)
        starts = engine.sphere.directions[engine.reachability.mask(engine.sphere.directions)]
        outcomes = []
        for truth, start, episode_rng in planned_episodes(models, starts, seed, trials):  # the same for every planner
            vcam = VirtualCamera(truth, CAMERA, params.reachability, episode_rng, 3.0, engine.sphere.directions)
            outcomes.append(run_episode(engine, vcam, start, episode_rng))
        s = summarise_episodes(outcomes, planner)
        print(json.dumps({"set": config.stem, **s}), flush=True)
        rows.append({"set": config.stem, **s})
    nbv, rnd = rows[0], rows[1]
    if rnd["moves_mean"] > 0:
        reduction = 1.0 - nbv["moves_mean"] / rnd["moves_mean"]
        ceiling = 1.0 - nbv["multi_view_share"] / rnd["moves_mean"]
        print(f"{config.stem}: NBV needs {reduction:.1%} fewer moves than random "
              f"({nbv['moves_mean']:.3f} vs {rnd['moves_mean']:.3f} per episode); ceiling for any planner "
              f"{ceiling:.1%} (one move for each of the {nbv['multi_view_share']:.1%} episodes that go on "
              f"past the first view, min_views {min_views})")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--hard-trials", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-views", type=int, default=ActiveParams().min_views,
                    help="views before a settled answer may stop an episode (config/active.yaml: 2)")
    args = ap.parse_args()
    rows = run_set("objects.yaml", args.trials, args.seed, args.min_views)
    if args.hard_trials:
        rows += run_set("hard_set.yaml", args.hard_trials, args.seed, args.min_views)
    print("\n## Episodes: NBV against random and fixed scan order (same episodes per planner)")
    print(table(rows, ["set", "planner", "trials", "success_rate", "object_rate", "mean_views", "p95_views",
                       "multi_view_share", "ambiguous_first_view_share", "moves_mean", "mean_planning_ms",
                       "mean_step_ms", "planning_share", "median_held_out_iou"]))


if __name__ == "__main__":
    main()
