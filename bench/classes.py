"""Method C on a human phenotype gallery, side by side with the paper's 2D baselines.

Trains (or reuses from the cache) a class model of config/human_classes.yaml, then classifies
queries of a random class in a random walk or jumping-jack phase (not the training phases) from
a random camera, with: the 3D-prior method (forests + chamfer verification at each class's
fitted pose and camera), the same against the stored templates of the training grid; the shape
forest F_S alone (a single random forest on shape labels) and a Gini-criterion forest on the same data;
oriented chamfer matching against the gallery's canonical silhouettes; histograms of shape
context (codebook of 100, chi-squared) and of inner-distance shape context, against the same
gallery. Prints top-1 per method and time per query.

    .venv/bin/python bench/classes.py [--queries 120] [--seed 5] [--poses 20 --cameras 20 ...]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from common import ROOT

from fd_active_recog.classes.chamfer import mask_chamfer
from fd_active_recog.classes.features import align_silhouette, features, integral_images
from fd_active_recog.classes.fitting import FitParams
from fd_active_recog.classes.forest import ForestParams, RandomForest
from fd_active_recog.classes.priors import human_family
from fd_active_recog.classes.recognizer import ClassRecognizer, ClassRecognizerParams
from fd_active_recog.classes.shape_context import (
    Codebook,
    chi2_distance,
    contour_points,
    inner_distance_shape_contexts,
    shape_contexts,
)
from fd_active_recog.classes.training import (
    ClassTrainingParams,
    load_class_model,
    params_from,
    read_classes,
    render_aligned,
    train_class_model,
)
from fd_active_recog.config import read_yaml
from fd_active_recog.errors import ConfigError
from fd_active_recog.paths import cache_dir

GALLERY = ROOT / "config" / "human_classes.yaml"
SIZE = 120  # query render size before alignment


def model_for(params: ClassTrainingParams):
    """The cached model of the gallery for these training parameters, trained when missing."""
    fam = human_family()
    gallery = read_classes(GALLERY, fam.parameters, fam.validate)
    import hashlib

    import fd_active_recog.classes.features as features_module
    import fd_active_recog.classes.forest as forest
    import fd_active_recog.classes.forest_kernel as forest_kernel
    import fd_active_recog.classes.training as training
    import fd_active_recog.objects.outline_kernel as outline_kernel
    import fd_active_recog.objects.silhouette_mesh as silhouette_mesh

    # Keyed by the code that makes the model too (synthesis, renderer, features, forests): a model
    # built by other code is not reused.
    code = hashlib.sha256(b"".join(Path(m.__file__).read_bytes() for m in (
        training, features_module, silhouette_mesh, outline_kernel, forest, forest_kernel))).hexdigest()[:12]
    key = "_".join(str(v) for v in (params.poses, params.cameras, params.perturbations, params.features,
                                     params.trees, params.depth, params.seed, code))
    path = cache_dir() / "bench" / f"human_classes_{key}"
    try:
        return load_class_model(path), None
    except ConfigError:
        pass
    t0 = time.perf_counter()
    model = train_class_model("human", human_family, gallery, params, progress=False)
    model.save(path)
    return model, time.perf_counter() - t0


def queries(model, count: int, seed: int, with_scene: bool = False):
    """(class index, mask) of random phenotype, motion phase and camera; with `with_scene`, also
    the mesh and camera direction, for a second view of the same scene."""
    fam = human_family()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        s = int(rng.integers(len(model.classes)))
        motion = "walk" if rng.random() < 0.5 else "jumping_jack"
        mesh = fam.mesh(model.classes[s].shape, fam.pose(motion, float(rng.uniform(0, 1))))
        az, el = rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(-15, 35))
        d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        out.append((s, view_of(mesh, d)) + ((mesh, d) if with_scene else ()))
    return out


def view_of(mesh, direction: np.ndarray) -> np.ndarray:
    """The padded binary silhouette of a mesh from a camera direction."""
    aligned = render_aligned(np.asarray(mesh.vertices), np.asarray(mesh.faces), direction[None], SIZE)[0]
    return np.pad(aligned >= 128, 8)


def active(model, rec, count: int, seed: int) -> None:
    """One view against one view plus a planned second view, a random one (the mean over every
    turn: the exact expectation of a uniformly drawn turn) and the best turn in hindsight."""
    from fd_active_recog.classes.active import OFFSETS_DEG, fuse, plan_second_view, turned

    fam = human_family()
    names = [c.name for c in model.classes]
    hits = {"one view": 0.0, "planned second view": 0.0, "random second view (mean over the turns)": 0.0,
            "best turn in hindsight": 0.0}
    plan_ms = []
    for s, mask, mesh, d in queries(model, count, seed + 2, with_scene=True):
        first = rec.recognize_mask(mask)
        hits["one view"] += first.classes[0]["class"] == names[s]
        t0 = time.perf_counter()
        planned = plan_second_view(model, fam, first)
        plan_ms.append((time.perf_counter() - t0) * 1e3)
        right = {off: fuse([first, rec.recognize_mask(view_of(mesh, turned(d, off)))], names)[0]["class"] == names[s]
                 for off in OFFSETS_DEG}
        hits["planned second view"] += right[planned]
        hits["random second view (mean over the turns)"] += np.mean(list(right.values()))
        hits["best turn in hindsight"] += any(right.values())
    print(f"\n## Active class recognition: {count} scenes, a second view by an azimuth turn of 30-330 degrees")
    print("| views | top-1 % |")
    print("|---|---|")
    for name, h in hits.items():
        print(f"| {name} | {100 * h / count:.1f} |")
    print(f"- planning the second view: median {np.median(plan_ms):.0f} ms")


def episode(engine, body, centre: np.ndarray, direction: np.ndarray,
            camera) -> tuple[str | None, str | None, int, list]:
    """One engine episode on a body in the world (first camera at `direction`): the answer after the
    first view, the final answer, the views taken and the planning times (ms)."""
    from fd_active_recog.active.nbv import camera_pose

    engine.reset()
    T = camera_pose(centre, direction, engine.params.reachability.distance)
    first = None
    while T is not None:
        mask = body.render(np.linalg.inv(T), camera).full()
        engine.observe(np.where(mask, 40, 220).astype(np.uint8), camera, T)
        if first is None:
            first = engine.result().object
        T = engine.next_view()
    # The views chosen by the planner's energy, not to confirm a settled answer (min_views).
    plans = [s.timings_ms["planning"] for s in engine.steps if s.plan is not None and not s.plan.confirming]
    return first, engine.result().object, len(engine.steps), plans


def engine_episodes(model, rec, count: int, seed: int) -> None:
    """Method C as the engine's class cue, on the active comparison's scenes rendered at 640x480 and
    segmented: the engine's next best view against its random planner, for exactly two views and
    for free episodes (stop rules on, at most four views)."""
    from fd_active_recog.active.engine import Engine, EpisodeParams
    from fd_active_recog.active.nbv import Reachability
    from fd_active_recog.classes.cue import ClassCue
    from fd_active_recog.geometry.camera import intrinsics_for_fov
    from fd_active_recog.objects.silhouette_mesh import SilhouetteMesh

    names = [c.name for c in model.classes]
    camera = intrinsics_for_fov(640, 480, 60.0)
    # The training cameras' elevations, 4 m away (the body fills some 240 of the 480 rows).
    reach = Reachability(elevation_min_deg=-15.0, elevation_max_deg=35.0, distance=4.0)
    # Two views always: a first view that settles the class is confirmed from a second (min_views).
    two = EpisodeParams(max_views=2, min_views=2, reachability=reach)
    free = EpisodeParams(max_views=4, min_views=1, reachability=reach)
    cue = ClassCue(rec)
    runs = {"two views, next best view": (two, "nbv", 0), "two views, random second view (seed 1)": (two, "random", 1),
            "two views, random second view (seed 2)": (two, "random", 2),
            "free episode, next best view": (free, "nbv", 0), "free episode, random views": (free, "random", 1)}
    engines = {k: Engine(cue.catalogue(), [cue], p, planner=kind, seed=sd) for k, (p, kind, sd) in runs.items()}
    hits = {k: 0 for k in ["one view", *runs]}
    views = {k: [] for k in runs}
    plan_ms = []
    for s, _, mesh, d in queries(model, count, seed + 2, with_scene=True):
        v = np.asarray(mesh.vertices)
        body = SilhouetteMesh.of(v, np.asarray(mesh.faces), closed=True, weld=False)
        centre = (v.min(axis=0) + v.max(axis=0)) / 2.0
        for k, engine in engines.items():
            first, final, n, plans = episode(engine, body, centre, d, camera)
            if k == "two views, next best view":
                hits["one view"] += first == names[s]
                plan_ms += plans
            hits[k] += final == names[s]
            views[k].append(n)
    print(f"\n## Method C as the engine's class cue: {count} scenes (those of the active comparison), 640x480 "
          "images segmented, second views anywhere the arm reaches (elevation -15..35 degrees)")
    print("| episode | top-1 % | mean views |")
    print("|---|---|---|")
    for k, h in hits.items():
        print(f"| {k} | {100 * h / count:.1f} | {np.mean(views[k]) if k in views else 1.0:.2f} |")
    print(f"- two views, next best view: the second view planned by its energy in {len(plan_ms)} scenes (in the "
          "others the first view settled the class and was confirmed from 60 degrees away)"
          + (f"; planning median {np.median(plan_ms):.0f} ms, p95 {np.percentile(plan_ms, 95):.0f} ms"
             if plan_ms else ""))


def gallery_silhouettes(model) -> list[np.ndarray]:
    """One canonical silhouette per class: the rest pose seen from the front."""
    fam = human_family()
    front = np.array([[0.0, -1.0, 0.0]])
    out = []
    for c in model.classes:
        mesh = fam.mesh(c.shape, None)
        out.append(render_aligned(np.asarray(mesh.vertices), np.asarray(mesh.faces), front, SIZE)[0] >= 128)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=120)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--active", type=int, default=60, help="scenes of the active (two-view) comparison; 0: none")
    ap.add_argument("--engine", type=int, default=60, help="scenes of the engine's class-cue episodes; 0: none")
    for name in ("poses", "cameras", "perturbations", "features", "trees", "depth"):
        ap.add_argument(f"--{name}", type=int)
    args = ap.parse_args()
    doc = read_yaml(GALLERY, ConfigError, "classes file")
    over = {k: getattr(args, k) for k in ("poses", "cameras", "perturbations", "features", "trees", "depth")
            if getattr(args, k) is not None}
    params = params_from({**doc["training"], **over})
    model, train_s = model_for(params)
    n_train = model.manifest["training_silhouettes"]
    print(f"gallery: {len(model.classes)} classes; {len(model.poses)} poses x {len(model.directions)} cameras; "
          f"{n_train} training silhouettes; "
          + (f"trained in {train_s:.1f} s" if train_s else f"model from the cache ({model.manifest['seconds']} s)"))
    qs = queries(model, args.queries, args.seed)
    truth = np.array([s for s, _ in qs])
    rec = ClassRecognizer(model)
    results: dict[str, tuple[np.ndarray, list[float]]] = {}

    def run(name, fn):
        preds, ms = [], []
        for _, mask in qs:
            t0 = time.perf_counter()
            preds.append(fn(mask))
            ms.append((time.perf_counter() - t0) * 1e3)
        results[name] = (np.array(preds), ms)

    names = [c.name for c in model.classes]
    run("3D prior: forests + chamfer verification at fitted poses (method C)", lambda m: names.index(
        rec.recognize_mask(m).classes[0]["class"]))
    grid = ClassRecognizer(model, ClassRecognizerParams(fit=FitParams(enabled=False)))
    run("method C verified at the training grid's templates (no fit)", lambda m: names.index(
        grid.recognize_mask(m).classes[0]["class"]))
    run("shape forest F_S alone (similarity-aware)", lambda m: int(np.argmax(
        rec.probabilities(align_silhouette(m, model.size))[0])))
    # A Gini forest on the same synthetic set, as the single-forest baseline.
    imgs = model.templates.reshape(-1, model.size, model.size).astype(np.float32) / 255.0
    X = features(integral_images(imgs, np.float32), model.pairs)
    y = np.indices(model.templates.shape[:3]).reshape(3, -1)[0]
    t0 = time.perf_counter()
    gini = RandomForest.fit(X, y, ForestParams(n_trees=params.trees, max_depth=params.depth, seed=params.seed),
                            n_classes=len(model.classes))
    print(f"Gini forest trained in {time.perf_counter() - t0:.1f} s")
    run("single forest, Gini (baseline)", lambda m: int(np.argmax(gini.predict_proba(features(
        integral_images(align_silhouette(m, model.size)[None], np.float32), model.pairs))[0])))
    gallery = [align_silhouette(g, model.size) >= 0.5 for g in gallery_silhouettes(model)]
    run("oriented chamfer to the gallery (baseline)", lambda m: int(np.argmin(
        [mask_chamfer(align_silhouette(m, model.size) >= 0.5, g) for g in gallery])))
    # Shape-context codebooks from the training silhouettes (a sample) and the gallery.
    rng = np.random.default_rng(0)
    sample = imgs[rng.choice(len(imgs), size=min(300, len(imgs)), replace=False)] >= 0.5
    sc_train = np.concatenate([shape_contexts(contour_points(s, 100)) for s in sample])
    book = Codebook.fit(sc_train, k=100, seed=0)
    g_hist = [book.histogram(shape_contexts(contour_points(g, 100))) for g in gallery]
    run("histogram of shape context, k=100, chi2 (baseline)", lambda m: int(np.argmin(
        [chi2_distance(book.histogram(shape_contexts(contour_points(align_silhouette(m, model.size) >= 0.5, 100))),
                       h) for h in g_hist])))
    id_train = np.concatenate([inner_distance_shape_contexts(contour_points(s, 60), s) for s in sample[:80]])
    id_book = Codebook.fit(id_train, k=100, seed=0)
    g_id = [id_book.histogram(inner_distance_shape_contexts(contour_points(g, 60), g)) for g in gallery]

    def idsc(m):
        a = align_silhouette(m, model.size) >= 0.5
        h = id_book.histogram(inner_distance_shape_contexts(contour_points(a, 60), a))
        return int(np.argmin([chi2_distance(h, g) for g in g_id]))

    run("inner-distance shape context, k=100, chi2 (baseline)", idsc)
    print(f"\n## {len(qs)} queries, {len(model.classes)} classes (chance {100 / len(model.classes):.1f} %)")
    print("| method | top-1 % | median ms per query | p95 ms |")
    print("|---|---|---|---|")
    for name, (pred, ms) in results.items():
        print(f"| {name} | {100 * np.mean(pred == truth):.1f} | {np.median(ms):.1f} | {np.percentile(ms, 95):.1f} |")
    if args.active:
        active(model, rec, args.active, args.seed)
    if args.engine:
        engine_episodes(model, rec, args.engine, args.seed)


if __name__ == "__main__":
    main()
