"""`fd-active-recog`: build databases, recognise images, render test scenes, run the demo."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from .active.nbv import ONLINE_PLANNERS, PlannerKind
from .arguments import (
    RECORD_HELP,
    OneLineParser,
    add_record_arguments,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
)
from .depth.views import DepthSettings
from .errors import ConfigError, FdError, ImageError
from .geometry.camera import intrinsics_for_fov, load_camera_info
from .geometry.viewsphere import view_sphere_for_count
from .io.images import read_depth, read_image
from .objects.models import ObjectModel, OnMissing, load_mesh_model, load_objects_config, rebuild_models
from .paths import cache_dir, default_config_path
from .pipeline import ActiveParams, CueMode, SingleViewFusion, make_engine
from .silhouette.contour import ContourResult
from .silhouette.database import (
    BuildSettings,
    Database,
    build_database,
    config_views,
    is_database_file,
    load_database,
    load_or_build,
    settings_from,
)
from .silhouette.recognizer import RecognizerParams, SingleViewRecognizer, ViewResult


def _settings_from(args: argparse.Namespace, defaults: dict) -> BuildSettings:
    keys = ("chi", "clusters", "distance", "image_size", "n_samples", "seed")
    return settings_from(defaults, {key: getattr(args, key, None) for key in keys})


def load_models(args: argparse.Namespace) -> tuple[list[ObjectModel], dict]:
    """Models from --config or from mesh paths (metres, named by file stem)."""
    if args.config and args.meshes:
        raise ConfigError("give mesh files or --config, not both")
    if args.config:
        return load_objects_config(args.config)
    if not args.meshes:
        raise ConfigError("no meshes given (pass mesh files, or --config config/objects.yaml)")
    models = [load_mesh_model(m) for m in args.meshes]
    names = [m.name for m in models]
    if len(set(names)) != len(names):
        raise ConfigError(f"mesh file stems must be unique (they name the objects): {names}")
    return models, {}


def warn_about_scale(models: list[ObjectModel], largest: float = 5.0) -> None:
    """Meshes are in metres; one many metres across is most likely in millimetres."""
    for m in models:
        size = float(np.max(m.extents))
        if size > largest:
            print(f"fd-active-recog: warning: {m.name} is {size:.4g} m across; meshes are read in metres "
                  "(for a file in millimetres use --config with 'scale: 0.001')", file=sys.stderr)


def check_output_file(out: Path, inputs: list[str]) -> None:
    """Refuse, before any rendering, a database target that cannot be written or must not be
    overwritten (a folder, an input mesh, another kind of file)."""
    if out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give a file name such as {out / 'objects.npz'}")
    if any(out.resolve() == Path(m).resolve() for m in inputs):
        raise ConfigError(f"--out {out} is one of the input meshes")
    if out.exists() and out.suffix != ".npz" and not is_database_file(out):
        raise ConfigError(f"--out {out} exists and is not a database (.npz): refusing to overwrite it")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the folder of --out {out}: {exc.strerror or exc}") from None
    if not os.access(out.parent, os.W_OK):
        raise ConfigError(f"cannot write to {out.parent}")


def save_database(db: Database, out: Path) -> None:
    """Save, turning a failed write (disk full, permissions) into a one-line error."""
    try:
        db.save(out)
    except OSError as exc:
        raise ConfigError(f"cannot write {out}: {exc.strerror or exc} (any old file there is kept)") from None


def cmd_build_db(args: argparse.Namespace) -> int:
    """Build a database file from meshes."""
    models, defaults = load_models(args)
    check_output_file(args.out, args.meshes + ([args.config] if args.config else []))
    warn_about_scale(models)
    views = args.views if args.views is not None else config_views(defaults)
    sphere = view_sphere_for_count(views)
    settings = _settings_from(args, defaults)
    t0 = time.perf_counter()
    depth = None
    if args.depth or args.depth_descriptors:
        block = dict(defaults.get("depth") or {})
        if args.depth_descriptors:
            block["descriptors"] = args.depth_descriptors
            if block.get("match_descriptor", "cvfh") not in args.depth_descriptors:
                block["match_descriptor"] = args.depth_descriptors[0]
        depth = DepthSettings.from_mapping(block, "database.depth")
    db = build_database(models, sphere, settings, progress=not args.quiet, workers=args.workers, depth=depth)
    save_database(db, args.out)
    elapsed = time.perf_counter() - t0
    summary = {
        "database": str(args.out),
        "objects": db.object_names,
        "views_per_object": len(sphere),
        "database_views": len(db.view_object),
        "K": db.K,
        "clusters": len(db.prototypes),
        "depth": None if db.depth is None else {
            d: int(len(s)) for d, s in db.depth.signatures.items()},
        "seconds": round(elapsed, 3),
        "seconds_per_object": round(elapsed / len(models), 3),
    }
    print(json.dumps(summary))
    return 0


def cmd_recognize(args: argparse.Namespace) -> int:
    """Recognise images: one JSON line per image."""
    db = load_database(args.db)
    camera = load_camera_info(args.camera_info)
    params = RecognizerParams.from_file(args.params)
    if args.no_clusters:
        params = replace(params, use_clusters=False)
    if args.max_renders is not None:
        params = replace(params, verify=replace(params.verify, max_renders=args.max_renders))
    # Views whose leading objects lack a mesh are ranked by descriptor cost alone.
    models = rebuild_models(
        db.manifest, OnMissing.WARN,
        consequence="ambiguous views that need it are ranked by descriptors only, without verification",
    ) if params.verify.enabled and not args.no_verify else None
    recognizer = SingleViewRecognizer(db, params, models)
    depths = args.depth or []
    if depths and len(depths) != len(args.images):
        raise ConfigError(f"{len(depths)} --depth files for {len(args.images)} images: give one per image, in order")
    cue = args.cue or (CueMode.FUSED if depths and db.depth is not None else CueMode.SILHOUETTE)
    if cue != CueMode.SILHOUETTE and not depths:
        raise ConfigError(f"--cue {cue} needs a --depth image per image")
    if depths and db.depth is None:
        raise ConfigError(f"{args.db} holds no depth signatures: rebuild it with 'build-db --depth' to use --depth")
    if models is None and cue != CueMode.SILHOUETTE:
        models = rebuild_models(db.manifest, OnMissing.WARN, consequence="poses from depth are not refined by ICP")
    fusion = SingleViewFusion(db, cue, recognizer, models)
    failures = 0
    for k, path in enumerate(args.images):
        t0 = time.perf_counter()
        try:
            image = read_image(path)
            depth, depth_error = None, None
            if depths:
                try:
                    depth = read_depth(depths[k])
                    mismatch = camera.size_mismatch(depth.shape)
                    if mismatch:
                        raise ImageError(f"depth {depths[k]}: {mismatch}")
                except ImageError as exc:
                    depth, depth_error = None, str(exc)
            try:
                out = fusion.recognize(image, camera, args.distance, depth)
            except ImageError as exc:
                raise ImageError(f"{path}: {exc}") from None
            if depths and depth is None:
                # A bad depth image is this line's flag; the silhouette cue still answers.
                out["depth"] = {"error": depth_error}
                out["flags"] = {**out["flags"], "depth_unusable": True}
        except ImageError as exc:
            failures += 1
            # The same keys as every other line, so that a reader needs no special case.
            ms = {"total": round((time.perf_counter() - t0) * 1e3, 4)}
            out = {**ViewResult([], ContourResult(None).flags(), False, ms, error=str(exc)).to_json(),
                   "cue": str(cue)}
        print(json.dumps({"image": str(path), **out}), flush=True)
    return 1 if failures else 0


def cmd_describe(args: argparse.Namespace) -> int:
    """One descriptor of paper B of a given cloud, as PCL would compute it (every point used)."""
    from scipy.spatial import cKDTree

    from .depth.cloud import OrientedCloud, estimate_normals
    from .depth.descriptors import DescribeParams, Descriptor, describe
    from .depth.vfh import CvfhParams
    from .io.point_clouds import read_cloud

    points, normals = read_cloud(args.cloud)
    if len(points) < 2:
        raise ConfigError(f"{args.cloud} has {len(points)} point(s); a descriptor needs at least 2")
    viewpoint = np.asarray(args.viewpoint if args.viewpoint else (0.0, 0.0, 0.0), float)
    tree = cKDTree(points)
    # Radii default to multiples of the cloud's spacing (median nearest-neighbour distance),
    # as a database view's radii are multiples of its voxel leaf.
    spacing = float(np.median(tree.query(points, 2)[0][:, 1]))
    defaults = DepthSettings().cloud
    normal_radius = args.normal_radius or defaults.normal_radius * spacing
    feature_radius = args.feature_radius or defaults.feature_radius * spacing
    timer_n = time.perf_counter()
    curvature = None
    if normals is None or args.normal_radius:
        normals, curvature = estimate_normals(points, normal_radius, viewpoint, tree)
    normals_ms = (time.perf_counter() - timer_n) * 1e3
    if curvature is None:
        # Given normals: the curvature CVFH filters by still comes from the neighbourhoods.
        _, curvature = estimate_normals(points, normal_radius, viewpoint, tree)
    ok = np.isfinite(normals).all(axis=1)
    cloud = OrientedCloud(points[ok], normals[ok], np.nan_to_num(curvature[ok], nan=1.0), spacing, viewpoint)
    cvfh = CvfhParams(cluster_tolerance=3 * spacing, radius_normals=normal_radius)
    params = DescribeParams(feature_radius, cvfh, tuple(viewpoint))
    t0 = time.perf_counter()
    hist = describe(cloud, Descriptor(args.descriptor), params)
    ms = (time.perf_counter() - t0) * 1e3
    doc = {
        "descriptor": args.descriptor,
        "points": int(len(cloud)),
        "points_without_normal": int((~ok).sum()),
        "normal_radius": normal_radius,
        "feature_radius": feature_radius,
        "viewpoint": viewpoint.tolist(),
        "histograms": [[None if not np.isfinite(x) else float(x) for x in row] for row in hist],
        "timings_ms": {"normals": round(normals_ms, 4), "descriptor": round(ms, 4)},
    }
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"{args.descriptor}: {len(cloud)} points, {len(hist)} histogram(s) of {hist.shape[1]} bins, "
              f"{ms:.1f} ms (normals {normals_ms:.1f} ms)")
    return 0


def cmd_render_scenes(args: argparse.Namespace) -> int:
    """Render test images of known objects in random poses, with ground truth."""
    from .objects.scenes import SceneRenderer, distance_range_for, random_pose

    models, _ = load_models(args)
    camera = intrinsics_for_fov(args.width, args.height, args.hfov)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; render-scenes writes a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create --out {out}: {exc.strerror or exc}") from None
    camera.save_yaml(out / "camera_info.yaml")
    rng = np.random.default_rng(args.seed)
    renderer = SceneRenderer(camera)
    truth = []
    for i in range(args.count):
        model = models[i % len(models)]
        # Distances follow the object's size: a crate and a screw both fill a fair part of the image.
        T = random_pose(rng, camera, distance_range_for(model.radius, camera))
        scene = renderer.render(model, T, rng, noise_sigma=args.noise)
        name = f"{i:04d}_{model.name}.png"
        cv2.imwrite(str(out / name), cv2.cvtColor(scene.image, cv2.COLOR_RGB2BGR))
        entry = {"image": name, "object": model.name, "T_cam_obj": scene.T_cam_obj.tolist()}
        if args.depth:
            depth = scene.depth.astype(np.float32)
            if args.depth_noise > 0:
                depth = np.where(depth > 0, depth + rng.normal(0.0, args.depth_noise, depth.shape), 0.0)
            entry["depth"] = f"{i:04d}_{model.name}_depth.npy"
            np.save(out / entry["depth"], depth.astype(np.float32))
        truth.append(entry)
    (out / "ground_truth.json").write_text(json.dumps(truth, indent=1))
    print(json.dumps({"out": str(out), "images": len(truth), "camera_info": str(out / "camera_info.yaml")}))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Main job on the bundled objects: build or reuse the database, then either one episode with
    the simulated arm and the recognizer as separate ROS 2 processes (default), or `--offline`
    episodes with the virtual camera and no ROS."""
    config = Path(args.config) if args.config else default_config_path()
    db_path = cache_dir() / f"{config.stem}_{args.views}.npz"
    print(f"database: {db_path}", file=sys.stderr)
    load_or_build(config, db_path, args.views)
    if args.offline:
        sim = argparse.Namespace(db=str(db_path), planner=args.planner, trials=args.count, seed=args.seed, json=True,
                                 params=None, max_views=None, objects=[args.object] if args.object else None,
                                 noise=3.0, cue=None, depth_noise=0.001)
        return cmd_simulate(sim)
    from .ros.demo import run_demo

    models, _ = load_objects_config(config)
    names = [m.name for m in models]
    if args.object and args.object not in names:
        raise ConfigError(f"--object {args.object!r} is not one of {names}")
    obj = args.object or names[int(np.random.default_rng(args.seed).integers(len(names)))]
    picture = Path(args.picture) if args.picture else cache_dir() / "demo" / f"episode_{obj}_{args.seed}.png"
    verdict = run_demo(db_path, config, obj, args.seed, args.planner, picture)
    print(json.dumps(verdict))
    return 0 if verdict["correct"] else 1


def cmd_simulate(args: argparse.Namespace) -> int:
    """Offline active-recognition episodes around rendered ground-truth objects."""
    from .active.episodes import VirtualCamera, planned_episodes, run_episode, summarise_episodes

    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {args.trials}")
    params = ActiveParams.from_file(args.params)
    if args.max_views is not None:
        params = replace(params, max_views=args.max_views)
    if args.cue:
        params = replace(params, use_silhouette=args.cue != CueMode.DEPTH, use_depth=args.cue != CueMode.SILHOUETTE)
    if args.db:
        db = load_database(args.db)
    else:
        config = default_config_path()
        db = load_or_build(config, cache_dir() / f"{config.stem}_320.npz", progress=not args.json)
    all_models = rebuild_models(db.manifest)
    models = all_models
    if args.objects:
        unknown = sorted(set(args.objects) - {m.name for m in models})
        if unknown:
            raise ConfigError(f"--objects not in the database: {unknown}")
        models = [m for m in models if m.name in args.objects]
    camera = intrinsics_for_fov(640, 480, 60.0)
    if args.cue and args.cue != CueMode.SILHOUETTE and db.depth is None:
        raise ConfigError(f"--cue {args.cue} needs a database built with 'build-db --depth'")
    engine = make_engine(db, params, planner=args.planner, seed=args.seed, models=all_models)
    depth_noise = args.depth_noise if any(c.name == "depth" for c in engine.cues) else None
    starts = engine.sphere.directions[engine.reachability.mask(engine.sphere.directions)]
    if len(starts) == 0:
        raise ConfigError("no reachable viewpoint: check the reachability limits")
    outcomes = []
    for truth, start, rng in planned_episodes(models, starts, args.seed, args.trials):
        vcam = VirtualCamera(truth, camera, params.reachability, rng, args.noise, engine.sphere.directions,
                             depth_noise)
        outcome = run_episode(engine, vcam, start, rng)
        outcomes.append(outcome)
        if args.json:
            print(json.dumps(outcome.to_json()), flush=True)
    summary = summarise_episodes(outcomes, args.planner)
    if not args.json:
        print(f"{args.planner}: {summary['success_rate']:.1%} success, {summary['mean_views']:.2f} views per episode "
              f"(p95 {summary['p95_views']:.0f}), planning {summary['mean_planning_ms']:.2f} ms per step",
              file=sys.stderr)
    print(json.dumps(summary))
    return 0


def cmd_classes(args: argparse.Namespace) -> int:
    """Method C: build a class model from a shape prior, or recognise classes in images."""
    from .classes import priors
    from .classes.recognizer import ClassRecognizer, ClassResult, hypothesis_view
    from .classes.training import load_class_model, params_from, read_classes, train_class_model
    from .config import read_yaml

    if args.classes_command == "build":
        prior = priors.family(args.prior)
        gallery = read_classes(args.classes, prior.parameters, prior.validate)
        doc = read_yaml(args.classes, ConfigError, "classes file")
        overrides = {k: getattr(args, k) for k in ("poses", "cameras", "perturbations", "features", "trees",
                                                   "depth", "seed") if getattr(args, k) is not None}
        params = params_from({**(doc.get("training") or {}), **overrides})
        out = Path(args.out)
        if out.exists() and not (out / "manifest.json").is_file():
            raise ConfigError(f"--out {out} exists and is not a class model: refusing to overwrite it")
        model = train_class_model(args.prior, priors.FACTORIES_BY_NAME[args.prior], gallery, params,
                                  workers=args.workers, progress=not args.quiet)
        try:
            model.save(out)
        except OSError as exc:
            raise ConfigError(f"cannot write {out}: {exc.strerror or exc} (any old model there is kept)") from None
        print(json.dumps({"model": str(out), "prior": args.prior, "classes": [c.name for c in gallery],
                          "poses": len(model.poses), "cameras": len(model.directions),
                          "training_silhouettes": model.manifest["training_silhouettes"],
                          "seconds": model.manifest["seconds"]}))
        return 0
    model = load_class_model(args.model)
    camera = load_camera_info(args.camera_info)
    from .classes.fitting import FitParams
    from .classes.recognizer import ClassRecognizerParams

    recognizer = ClassRecognizer(model, ClassRecognizerParams(fit=FitParams(enabled=not args.no_fit)))
    prior = priors.family(model.manifest["prior"]) if args.mesh_out else None
    failures = 0
    from .classes.cue import image_silhouette

    for path in args.images:
        t0 = time.perf_counter()
        try:
            image = read_image(path)
            mismatch = camera.size_mismatch(image.shape)
            if mismatch:
                raise ImageError(mismatch)
            mask, flags = image_silhouette(image)
            if mask is None:
                raise ImageError("no object found in the image")
            result = recognizer.recognize_mask(mask)  # raises for a border-cut silhouette
            out = result.to_json()
            out["flags"] = {**out["flags"], **flags}
            if prior is not None and result.best is not None:
                Path(args.mesh_out).mkdir(parents=True, exist_ok=True)
                winner = result.fit.class_index if result.fit is not None else result.best[0]
                motion, phase, _ = hypothesis_view(model, result.best, result.fit, result.fits, winner)
                mesh = prior.mesh(result.shape, prior.pose(motion, phase))
                target = Path(args.mesh_out) / f"{Path(path).stem}.ply"
                mesh.export(target)
                out["mesh"] = str(target)
        except ImageError as exc:
            failures += 1
            out = ClassResult([], None, None, None, None,
                              {"total": round((time.perf_counter() - t0) * 1e3, 4)}, error=f"{path}: {exc}").to_json()
        print(json.dumps({"image": str(path), **out}), flush=True)
    return 1 if failures else 0


def cmd_bag(args: argparse.Namespace) -> int:
    """Bag sub-commands: info, record, play, recognize."""
    from .active.replay import recognize_bag
    from .io.bags import bag_info

    if args.bag_command == "info":
        print(json.dumps(bag_info(args.bag)))
        return 0
    if args.bag_command == "recognize":
        db = load_database(args.db)
        engine = make_engine(db, ActiveParams.from_file(args.params), args.planner, 0,
                        rebuild_models(db.manifest, OnMissing.WARN, consequence="the final pose is not refined"))
        print(json.dumps(recognize_bag(args.bag, engine, args.image_topic, args.pose_topic, args.info_topic)))
        return 0
    from .ros.bag_nodes import play, record_command

    if args.bag_command == "record":
        print(json.dumps(record_command(args)))
        return 0
    remap = {}
    for r in args.remap or []:
        old, sep, new = r.partition(":=")
        if not sep:
            raise ConfigError(f"--remap takes OLD:=NEW, got {r!r}")
        remap[old] = new
    print(json.dumps(play(args.bag, args.rate, args.start_offset, args.loop, args.topics, remap)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of every sub-command."""
    parser = OneLineParser(
        prog="fd-active-recog",
        description="Recognise known 3D objects and their 6-DoF pose from camera silhouettes "
        "(Fourier descriptors on a view-sphere database).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def add_model_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("meshes", nargs="*", metavar="MESH", help="mesh files in metres (OBJ, STL, PLY, OFF, DAE)")
        p.add_argument("--config", help="objects YAML (e.g. config/objects.yaml) instead of mesh files")

    b = sub.add_parser("build-db", help="render meshes from a view sphere into a database file")
    add_model_args(b)
    b.add_argument("--out", required=True, type=Path, help="database file to write (.npz)")
    b.add_argument("--views", type=positive_int,
                   help="viewpoints per object: 80 or 320 (faces), 42, 162, 642 ... (default 320)")
    b.add_argument("--chi", type=positive_float, help="descriptor reduction threshold, render pixels (default 0.05)")
    b.add_argument("--clusters", type=positive_int, help="k-means clusters (default 50)")
    b.add_argument("--distance", type=positive_float, help="render distance in metres (default 0.5)")
    b.add_argument("--image-size", type=positive_int, help="render image size in pixels (default 400)")
    b.add_argument("--n-samples", type=positive_int, help="contour samples N, a power of two (default 512)")
    b.add_argument("--seed", type=nonnegative_int, help="k-means seed (default 0)")
    b.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1,
                   help="render processes (default: all cores)")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.add_argument("--depth", action="store_true",
                   help="also render a depth view of every viewpoint and store its surface-normal descriptors")
    b.add_argument("--depth-descriptors", nargs="+", choices=["pfh", "fpfh", "shot", "vfh", "cvfh"],
                   help="which descriptors --depth stores (default fpfh shot vfh cvfh; the cue matches by "
                        "cvfh when stored, else by the first); implies --depth")
    b.set_defaults(func=cmd_build_db)

    r = sub.add_parser("recognize", help="recognise objects in images; prints one JSON line per image")
    r.add_argument("images", nargs="+", metavar="IMAGE")
    r.add_argument("--db", required=True, help="database file from build-db")
    r.add_argument("--camera-info", required=True, help="ROS camera_info YAML of the camera")
    r.add_argument("--distance", type=positive_float,
                   help="camera to object-centre distance in metres: enables the size cue")
    r.add_argument("--params", help="recognizer parameter YAML (see config/recognizer.yaml)")
    r.add_argument("--no-clusters", action="store_true", help="match against the whole database")
    r.add_argument("--no-verify", action="store_true",
                   help="rank ambiguous views by descriptor cost only, without fitting the meshes (faster)")
    r.add_argument("--max-renders", type=positive_int, metavar="N",
                   help="silhouette renders one verified view may make in all (default: "
                        f"recognizer.verify.max_renders of --params, else {RecognizerParams().verify.max_renders}); "
                        "bounds the time a verified view takes")
    r.add_argument("--depth", action="append", metavar="DEPTH",
                   help="depth image of each image, in order: .npy float32 metres or 16-bit PNG millimetres")
    r.add_argument("--cue", choices=[c.value for c in CueMode],
                   help="what ranks the candidates (default: fused with --depth, else silhouette)")
    r.set_defaults(func=cmd_recognize)

    de = sub.add_parser("describe", help="a surface-normal descriptor (PFH, FPFH, SHOT, VFH, CVFH) of a point cloud")
    de.add_argument("cloud", metavar="CLOUD", help=".pcd, .ply or .npy (N x 3 float32 metres, camera frame)")
    de.add_argument("--descriptor", required=True, choices=["pfh", "fpfh", "shot", "vfh", "cvfh"])
    de.add_argument("--normal-radius", type=positive_float,
                    help="estimate normals with this radius (metres; default: the file's normals, else 3 spacings)")
    de.add_argument("--feature-radius", type=positive_float,
                    help="descriptor radius, metres (default 5 x the median point spacing)")
    de.add_argument("--viewpoint", type=float, nargs=3, metavar=("X", "Y", "Z"),
                    help="sensor position the normals face and VFH's viewpoint (default 0 0 0)")
    de.add_argument("--json", action="store_true", help="print the JSON document")
    de.set_defaults(func=cmd_describe)

    s = sub.add_parser("render-scenes", help="render test images of objects in random poses, with ground truth")
    add_model_args(s)
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--count", type=positive_int, default=20)
    s.add_argument("--seed", type=nonnegative_int, default=0)
    s.add_argument("--depth", action="store_true", help="also write each view's depth (float32 metres, .npy)")
    s.add_argument("--depth-noise", type=nonnegative_float, default=0.0, help="depth noise sigma, metres")
    s.add_argument("--width", type=positive_int, default=640)
    s.add_argument("--height", type=positive_int, default=480)
    s.add_argument("--hfov", type=positive_float, default=60.0, help="horizontal field of view, degrees")
    s.add_argument("--noise", type=nonnegative_float, default=3.0, help="sensor noise sigma, grey levels")
    s.set_defaults(func=cmd_render_scenes)

    m = sub.add_parser("simulate", help="offline active-recognition episodes with a virtual camera")
    m.add_argument("--db", help="database (default: the bundled objects, built or reused from the cache)")
    m.add_argument("--planner", choices=list(PlannerKind), default=PlannerKind.NBV)
    m.add_argument("--trials", type=positive_int, default=20)
    m.add_argument("--seed", type=nonnegative_int, default=0)
    m.add_argument("--json", action="store_true", help="one JSON line per episode before the summary line")
    m.add_argument("--params", help="active-recognition parameter YAML (see config/active.yaml)")
    m.add_argument("--max-views", type=positive_int, help="override the max_views stop rule")
    m.add_argument("--objects", nargs="+", help="only these objects of the database")
    m.add_argument("--noise", type=nonnegative_float, default=3.0, help="sensor noise sigma, grey levels")
    m.add_argument("--cue", choices=[c.value for c in CueMode],
                   help="cues of the episodes (default: both when the database holds depth, else silhouette)")
    m.add_argument("--depth-noise", type=nonnegative_float, default=0.001,
                   help="depth noise sigma of the virtual camera, metres (used by the depth cue)")
    m.set_defaults(func=cmd_simulate)

    bag = sub.add_parser("bag", help="record, play, inspect and recognise rosbag2 bags (MCAP or sqlite3)")
    bag_sub = bag.add_subparsers(dest="bag_command", required=True)
    bi = bag_sub.add_parser("info", help="topics, types, counts and duration of a bag")
    bi.add_argument("bag")
    add_record_arguments(bag_sub.add_parser("record", help=RECORD_HELP))
    bp = bag_sub.add_parser("play", help="publish a bag with its original timing")
    bp.add_argument("bag")
    bp.add_argument("--rate", type=positive_float, default=1.0)
    bp.add_argument("--start-offset", type=nonnegative_float, default=0.0, help="seconds into the bag to start at")
    bp.add_argument("--loop", action="store_true")
    bp.add_argument("--topics", nargs="+", help="only these topics")
    bp.add_argument("--remap", nargs="+", help="OLD:=NEW topic names")
    bn = bag_sub.add_parser("recognize", help="recognise from a bag's (image, pose) pairs offline, no DDS")
    bn.add_argument("bag")
    bn.add_argument("--db", required=True)
    bn.add_argument("--params", help="active-recognition parameter YAML")
    bn.add_argument("--planner", choices=list(ONLINE_PLANNERS), default=PlannerKind.NBV)
    bn.add_argument("--image-topic", default="camera/image_raw")
    bn.add_argument("--pose-topic", default="camera/pose")
    bn.add_argument("--info-topic", default="camera/camera_info")
    bag.set_defaults(func=cmd_bag)

    cl = sub.add_parser("classes", help="class recognition from one silhouette with 3D shape priors (method C)")
    cl_sub = cl.add_subparsers(dest="classes_command", required=True)
    cb = cl_sub.add_parser("build", help="synthesise silhouettes from a shape prior and grow the forests")
    cb.add_argument("--prior", required=True, choices=["human", "lamp"], help="shape prior")
    cb.add_argument("--classes", required=True, help="gallery YAML: classes: [{name, shape: {...}}, ...]")
    cb.add_argument("--out", required=True, help="model folder to write")
    for name, what in (("poses", "poses M"), ("cameras", "cameras K"), ("perturbations", "perturbations R"),
                       ("features", "rectangle pairs D"), ("trees", "trees per forest"), ("depth", "tree depth")):
        cb.add_argument(f"--{name}", type=positive_int,
                        help=f"{what} (default: the YAML's training block, else built in)")
    cb.add_argument("--seed", type=nonnegative_int)
    cb.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1,
                    help="processes (default: all cores)")
    cb.add_argument("--quiet", action="store_true", help="no progress bars")
    cr = cl_sub.add_parser("recognize", help="rank the gallery's classes for each image; one JSON line per image")
    cr.add_argument("images", nargs="+", metavar="IMAGE")
    cr.add_argument("--model", required=True, help="model folder from 'classes build'")
    cr.add_argument("--camera-info", required=True, help="ROS camera_info YAML of the camera")
    cr.add_argument("--mesh-out", help="folder for each image's reconstruction (.ply)")
    cr.add_argument("--no-fit", action="store_true",
                    help="verify at the training grid's templates only (about 30 ms a query instead of 0.5 s; "
                         "less accurate, docs/classes.md)")
    cl.set_defaults(func=cmd_classes)

    d = sub.add_parser("demo", help="one active-recognition episode: simulated arm + recognizer over ROS 2")
    d.add_argument("--config", help="objects YAML (default: the bundled config/objects.yaml)")
    d.add_argument("--views", type=positive_int, default=320)
    d.add_argument("--object", help="object to place (default: a random default object)")
    d.add_argument("--seed", type=nonnegative_int, default=0, help="object choice, placement and noise")
    d.add_argument("--planner", choices=list(ONLINE_PLANNERS), default=PlannerKind.NBV)
    d.add_argument("--picture", help="where to write the episode picture (default: the cache folder)")
    d.add_argument("--offline", action="store_true", help="offline episodes with the virtual camera, no ROS")
    d.add_argument("--count", type=positive_int, default=19, help="episodes with --offline")
    d.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point: errors on bad input are one line on stderr and exit status 2."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already printed as one line
        return int(exc.code or 0)
    try:
        return int(args.func(args) or 0)
    except FdError as exc:
        print(f"fd-active-recog: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader went away (`... | head -1`): stop quietly, as other command-line tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
