"""Look-alike parts (config/lookalike_set.yaml): how much of the view sphere tells each pair apart,
and active episodes on them with every planner, on the same episodes.

    .venv/bin/python bench/lookalikes.py --trials 60 --seed 4242 --max-views 8

A database view tells a pair apart when the modulus residual (8) between the two parts' views
from that direction (same direction in both parts' frames, which the pair shares) exceeds both
one unit of silhouette cost (sigma_f of the hypotheses) and the residuals that a turn of either
part by half the view sphere's spacing makes there: a difference the per-view cost can see, and
that no offset from the nearest database view explains. The share is over the reachable views of
`config/active.yaml`'s reachability. Episodes run `fd-active-recog simulate` on the set's
database; the look-alike episodes are those whose true object belongs to a pair, and a move is
a view after the first.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
import yaml
from common import ROOT, get_database, table
from scipy.spatial.transform import Rotation

from fd_active_recog.active.hypotheses import HypothesisParams
from fd_active_recog.geometry.frames import make_transform
from fd_active_recog.objects.models import load_objects_config
from fd_active_recog.paths import cache_dir
from fd_active_recog.pipeline import ActiveParams
from fd_active_recog.silhouette.contour import contour_from_mask
from fd_active_recog.silhouette.database import BuildSettings, render_setup
from fd_active_recog.silhouette.descriptors import fourier_descriptors

CONFIG = ROOT / "config" / "lookalike_set.yaml"


def unit_moduli(model, R_obj_cam: np.ndarray, k_index: np.ndarray) -> np.ndarray:
    """|Z_k| / ||Z_k|| of the database-style silhouette of `model` seen with each camera rotation."""
    cam, d = render_setup(model, BuildSettings())
    rows = []
    for R in R_obj_cam:
        mask = model.silhouette_mesh.render(make_transform(R.T, [0.0, 0.0, d]), cam).full()
        contour = contour_from_mask(mask, 512, min_area_px=16)
        m = np.abs(fourier_descriptors(cam.normalize(contour.points))[k_index])
        rows.append(m / np.linalg.norm(m))
    return np.asarray(rows)


def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(8) normalised, row by row: 1 - cos^2 of the unit moduli."""
    return 1.0 - np.clip(np.einsum("ij,ij->i", a, b), 0.0, 1.0) ** 2


def pair_shares(db, models: dict, pairs: dict[str, list[str]], reachable: np.ndarray, seed: int) -> list[dict]:
    """Per pair: the share of database views (reachable ones, and all) that tell the two apart."""
    R_obj_cam = db.sphere.camera_rotations()
    d, nb = db.sphere.directions, db.sphere.neighbours
    spacing = np.degrees(np.arccos(np.clip(np.einsum("vi,vmi->vm", d, d[np.maximum(nb, 0)]), -1, 1)))[nb >= 0].mean()
    floor = HypothesisParams().sigma_f
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(len(R_obj_cam), 3))
    turn = Rotation.from_rotvec(np.radians(spacing / 2) * axes / np.linalg.norm(axes, axis=1, keepdims=True))
    turned = turn.as_matrix() @ R_obj_cam
    rows = []
    for a, b in pairs.values():
        ua, ub = (unit_moduli(models[n], R_obj_cam, db.k_index) for n in (a, b))
        ja, jb = (unit_moduli(models[n], turned, db.k_index) for n in (a, b))
        apart = residual(ua, ub)
        noise = np.maximum(residual(ua, ja), residual(ub, jb))
        told = apart > np.maximum(noise, floor)
        rows.append({"pair": f"{a} / {b}", "reachable_views": int(reachable.sum()),
                     "share_apart": float(told[reachable].mean()), "share_apart_all_views": float(told.mean()),
                     "residual_p90": float(np.quantile(apart, 0.9)), "noise_median": float(np.median(noise)),
                     "turn_deg": float(spacing / 2)})
    return rows


def simulate(db_path: str, planner: str, trials: int, seed: int, max_views: int) -> list[dict]:
    """The JSON lines of `fd-active-recog simulate` (episodes, then the summary)."""
    done = subprocess.run([sys.executable, "-m", "fd_active_recog.cli", "simulate", "--db", db_path, "--planner",
                           planner, "--trials", str(trials), "--seed", str(seed), "--max-views", str(max_views),
                           "--json"], capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"simulate --planner {planner} failed:\n{done.stderr[-2000:]}")
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--seed", type=int, default=4242)
    ap.add_argument("--max-views", type=int, default=8)
    ap.add_argument("--planners", nargs="+", default=["nbv", "random", "fixed", "oracle"])
    ap.add_argument("--move-budgets", type=int, nargs="*", default=[1, 2, 3],
                    help="also run each planner with --max-views 1 + B and report its look-alike success")
    args = ap.parse_args()

    doc = yaml.safe_load(CONFIG.read_text())
    pairs: dict[str, list[str]] = {}
    for o in doc["objects"]:
        if "pair" in o:
            pairs.setdefault(o["pair"], []).append(o["name"])
    models = {m.name: m for m in load_objects_config(CONFIG)[0]}
    db, _ = get_database(CONFIG, 320, 0.05)
    db_path = str(cache_dir() / "bench" / f"{CONFIG.stem}_320_0.05_50.npz")  # where get_database saved it
    # Reachability is a world-frame rule; here it is applied to each part in its canonical pose.
    reachable = ActiveParams.from_file(ROOT / "config" / "active.yaml").reachability.mask(db.sphere.directions)
    print(f"# {CONFIG.name}: {len(models)} objects, {len(pairs)} pairs; {int(reachable.sum())} of "
          f"{len(reachable)} views reachable")
    print(table(pair_shares(db, models, pairs, reachable, args.seed),
                ["pair", "reachable_views", "share_apart", "share_apart_all_views", "residual_p90",
                 "noise_median", "turn_deg"]))

    in_pair = {n for names in pairs.values() for n in names}
    rows = []
    for planner in args.planners:
        lines = simulate(db_path, planner, args.trials, args.seed, args.max_views)
        episodes, summary = lines[:-1], lines[-1]
        look = [e for e in episodes if e["truth"] in in_pair]
        moves = np.array([e["views"] - 1 for e in look])
        rows.append({"planner": planner, "episodes": len(episodes), "lookalike_episodes": len(look),
                     "lookalike_object_right": float(np.mean([e["object"] == e["truth"] for e in look])),
                     "lookalike_success": float(np.mean([e["success"] for e in look])),
                     "lookalike_moves_mean": float(moves.mean()),
                     "lookalike_moves_p95": float(np.percentile(moves, 95)),
                     "lookalike_camera_path_m": float(np.mean([e["camera_path_m"] for e in look])),
                     "success_rate": summary["success_rate"], "mean_views": summary["mean_views"],
                     "mean_planning_ms": summary["mean_planning_ms"]})
        for budget in args.move_budgets:
            capped = simulate(db_path, planner, args.trials, args.seed, 1 + budget)[:-1]
            rows[-1][f"lookalike_success_{budget}_moves"] = float(np.mean([e["success"] for e in capped
                                                                             if e["truth"] in in_pair]))
    print(table(rows, list(rows[0])))
    if {"nbv", "random"} <= set(args.planners):
        nbv, rnd = (next(r for r in rows if r["planner"] == p) for p in ("nbv", "random"))
        if rnd["lookalike_moves_mean"] > 0:
            fewer = 1 - nbv["lookalike_moves_mean"] / rnd["lookalike_moves_mean"]
            path = nbv["lookalike_camera_path_m"] / rnd["lookalike_camera_path_m"]
            print(f"NBV moves on look-alikes: {fewer:.1%} fewer than random; camera path {path:.2f} x random's")


if __name__ == "__main__":
    main()
