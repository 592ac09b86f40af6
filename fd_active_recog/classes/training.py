"""Method C's training: synthesise silhouettes from a shape prior, then grow the forests.

For a gallery of N classes (each a shape latent x_S of the prior), M poses x_A and K cameras,
every (class, pose, camera) silhouette is rendered with the package's exact rasteriser, aligned
and normalised to one size (`features.align_silhouette`), and described by D rectangle-pair
features. Three forests are grown on them with the similarity-aware diversity index: F_S on the
class labels, F_A on the pose labels, F_C on the camera labels; each index's Pi comes from the
mean distance between the meshes the labels stand for (the class meshes in the rest pose, the
pose meshes of the mean shape, the rest mesh seen from the two cameras), with sigma the median
of those distances. F_S also sees R perturbed copies of each class in the rest pose (shape
latents jittered by `shape_jitter`), as the paper's shape forest does. The aligned silhouettes
are kept: inference verifies its candidates against them.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from .. import __version__
from ..config import params_from_mapping, read_yaml
from ..errors import ConfigError
from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import look_at_rotation, make_transform
from ..objects.render import render_model_silhouette
from ..objects.silhouette_mesh import SilhouetteMesh
from .features import RectanglePairs, align_silhouette, features, integral_images
from .forest import BinnedFeatures, ForestParams, RandomForest, similarity_weights

FORMAT_NAME = "fd_active_recog.classes.model"
FORMAT_VERSION = 1
RENDER = CameraIntrinsics(256, 256, 400.0, 400.0, 127.5, 127.5, "none", ())
RENDER_DISTANCE_RADII = 4.0  # camera distance in bounding radii: any object fills ~200 of the 256 pixels


@dataclass(frozen=True)
class ClassTrainingParams:
    """Sizes of the synthetic training set and of the forests (paper: M = K = 50, R = 250,
    D = 12,000, 30 trees of depth 30)."""

    poses: int = 20  # M: phases of the prior's motions (human: walk cycle, jumping jacks), shared out
    cameras: int = 20  # K: azimuth all round, elevation -15..35 degrees
    perturbations: int = 20  # R: jittered rest-pose copies per class for F_S
    shape_jitter: float = 0.03  # sigma of the perturbations, in [0, 1] modifier units
    size: int = 64  # aligned silhouette side, pixels
    features: int = 2000  # D rectangle pairs
    trees: int = 10
    depth: int = 20
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("poses", "cameras", "size", "features", "trees", "depth"):
            if getattr(self, name) < 1:
                raise ConfigError(f"classes training: {name} must be >= 1, got {getattr(self, name)}")
        if self.poses < 2 or self.depth > 30:
            raise ConfigError("classes training: poses >= 2 and depth <= 30 are required")


@dataclass(frozen=True)
class GalleryClass:
    """One class of the gallery: its name and shape latent."""

    name: str
    shape: dict[str, float]


def read_classes(path: str | Path, parameters: Sequence[str], validate: Callable[[dict], dict]) -> list[GalleryClass]:
    """The gallery of a CLASSES.yaml (`classes: [{name, shape: {...}}, ...]`), checked by the prior."""
    doc = read_yaml(path, ConfigError, "classes file")
    entries = doc.get("classes") if isinstance(doc, dict) else None
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"{path}: expected 'classes:' with a list of {{name, shape}} entries")
    out, names = [], set()
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or "name" not in e:
            raise ConfigError(f"{path}: class {i} needs a name")
        name = str(e["name"])
        if name in names:
            raise ConfigError(f"{path}: class {name!r} appears twice")
        names.add(name)
        shape = e.get("shape") or {}
        if not isinstance(shape, dict):
            raise ConfigError(f"{path}: class {name!r}: shape must be a mapping of {', '.join(parameters)}")
        try:
            out.append(GalleryClass(name, validate(dict(shape))))
        except ConfigError as exc:
            raise ConfigError(f"{path}: class {name!r}: {exc}") from None
    if len(out) < 2:
        raise ConfigError(f"{path}: a gallery needs at least two classes")
    return out


def pose_latents(count: int, motions: Sequence[str] = ("walk", "jumping_jack")) -> list[tuple[str, float]]:
    """M pose latents (motion, phase): the motions' phases, evenly spaced, the count shared out."""
    out = []
    for i, motion in enumerate(motions):
        n = count // len(motions) + (1 if i < count % len(motions) else 0)
        out += [(motion, k / n) for k in range(n)]
    return out


def camera_directions(count: int, seed: int) -> np.ndarray:
    """K camera directions (from the body towards the camera): azimuth all round, elevation -15..35 deg."""
    rng = np.random.default_rng(seed)
    az = (np.arange(count) + rng.uniform(0, 1, count)) * 2 * np.pi / count
    el = np.radians(rng.uniform(-15.0, 35.0, count))
    return np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def view_transforms(directions: np.ndarray, radius: float,
                    distance_radii: float = RENDER_DISTANCE_RADII) -> np.ndarray:
    """T_cam_mesh (K, 4, 4) of the synthesis cameras: looking at the mesh's centre from each direction,
    `distance_radii` bounding radii away."""
    R_obj_cam = look_at_rotation(-np.atleast_2d(np.asarray(directions, dtype=np.float64)))
    return np.stack([make_transform(R.T, [0.0, 0.0, distance_radii * radius]) for R in R_obj_cam])


def render_aligned(vertices: np.ndarray, faces: np.ndarray, directions: np.ndarray, size: int) -> np.ndarray:
    """Aligned silhouettes (K, size, size) uint8 0..255 of a mesh (centred) seen from each direction."""
    out = np.zeros((len(directions), size, size), np.uint8)
    # For many directions the mesh is prepared once for the compiled renderer (the same pixels,
    # 0.3 ms a view for the 27k-face body against 3.4 ms, after 20 ms of preparation).
    prepared = SilhouetteMesh.of(vertices, faces, closed=True, weld=False) if len(directions) >= 8 else None
    for k, T in enumerate(view_transforms(directions, float(np.linalg.norm(vertices, axis=1).max()))):
        mask = (prepared.render(T, RENDER).full() if prepared is not None
                else render_model_silhouette(vertices, faces, T, RENDER, closed=True))
        if mask.any():
            out[k] = np.round(align_silhouette(mask, size) * 255).astype(np.uint8)
    return out


def _render_job(args: tuple) -> np.ndarray:
    prior_factory, shape, pose, directions, size = args
    prior = prior_factory()
    mesh = prior.mesh(shape, prior.pose(*pose) if pose is not None else None, origin="centre")
    return render_aligned(np.asarray(mesh.vertices), np.asarray(mesh.faces), directions, size)


def _mean_vertex_distances(vertex_sets: list[np.ndarray]) -> np.ndarray:
    """Mean distance between corresponding vertices of every pair of meshes of one topology."""
    V = np.stack(vertex_sets).astype(np.float32)[:, :: max(1, vertex_sets[0].shape[0] // 2000)]
    n = len(V)
    D = np.zeros((n, n))
    for i in range(n):
        D[i] = np.linalg.norm(V - V[i], axis=2).mean(axis=1)
    return D


def _sigma(D: np.ndarray) -> float:
    off = D[~np.eye(len(D), dtype=bool)]
    positive = off[off > 0]
    return float(np.median(positive)) if len(positive) else 1.0


@dataclass
class ClassModel:
    """A trained class model: gallery, latents, the three forests and the aligned training silhouettes."""

    manifest: dict
    pairs: RectanglePairs
    forest_shape: RandomForest
    forest_pose: RandomForest
    forest_camera: RandomForest
    templates: np.ndarray  # (N, M, K, size, size) uint8 aligned silhouettes of every combination
    directions: np.ndarray  # (K, 3)

    @property
    def classes(self) -> list[GalleryClass]:
        """The gallery, in label order."""
        return [GalleryClass(c["name"], dict(c["shape"])) for c in self.manifest["classes"]]

    @property
    def poses(self) -> list[tuple[str, float]]:
        """Pose latents, in label order."""
        return [(str(f), float(p)) for f, p in self.manifest["poses"]]

    @property
    def size(self) -> int:
        """Aligned silhouette side."""
        return int(self.manifest["params"]["size"])

    def save(self, path: str | Path) -> None:
        """Write the model folder atomically: a temporary folder beside it, then a rename."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
        try:
            (tmp / "manifest.json").write_text(json.dumps(self.manifest, indent=1))
            np.savez(tmp / "arrays.npz", rectangles=self.pairs.rects, templates=self.templates,
                     directions=self.directions)
            self.forest_shape.save(tmp / "forest_shape.npz")
            self.forest_pose.save(tmp / "forest_pose.npz")
            self.forest_camera.save(tmp / "forest_camera.npz")
            if target.exists():
                old = target.with_name(f".{target.name}.old")
                shutil.rmtree(old, ignore_errors=True)
                target.rename(old)
                tmp.rename(target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                tmp.rename(target)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


def load_class_model(path: str | Path) -> ClassModel:
    """Read and check a model folder written by `classes build`; any problem is a ConfigError naming it."""
    from .forest import load_forest

    p = Path(path)
    if not (p / "manifest.json").is_file():
        raise ConfigError(f"{p} is not a class model (no manifest.json; build one with "
                          "'fd-active-recog classes build')")
    try:
        manifest = json.loads((p / "manifest.json").read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{p}: unreadable manifest: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
        raise ConfigError(f"{p} is not an fd_active_recog class model")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ConfigError(f"{p} has class model version {manifest.get('format_version')!r}, this build reads "
                          f"version {FORMAT_VERSION}: rebuild it with 'fd-active-recog classes build'")
    try:
        with np.load(p / "arrays.npz", allow_pickle=False) as a:
            rects, templates, directions = a["rectangles"], a["templates"], a["directions"]
        params = manifest["params"]
        model = ClassModel(manifest, RectanglePairs(rects, (params["size"], params["size"])),
                           load_forest(p / "forest_shape.npz"), load_forest(p / "forest_pose.npz"),
                           load_forest(p / "forest_camera.npz"), templates, directions)
        n, m, k = len(manifest["classes"]), len(manifest["poses"]), len(directions)
        if templates.shape[:3] != (n, m, k) or model.forest_shape.n_classes != n \
                or model.forest_pose.n_classes != m or model.forest_camera.n_classes != k:
            raise ValueError("forests, templates and manifest disagree")
    except ConfigError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise ConfigError(f"{p} is a damaged class model: {exc}") from None
    return model


def train_class_model(prior_name: str, prior_factory: Callable[[], Any], gallery: list[GalleryClass],
                      params: ClassTrainingParams = ClassTrainingParams(), workers: int | None = None,
                      progress: bool = True) -> ClassModel:
    """Synthesise the training silhouettes and grow F_S, F_A and F_C (see the module docstring)."""
    started = time.perf_counter()
    workers = workers or os.cpu_count() or 1
    prior = prior_factory()
    poses = pose_latents(params.poses, prior.motions)
    directions = camera_directions(params.cameras, params.seed)
    rng = np.random.default_rng(params.seed)
    jobs = [(prior_factory, c.shape, pose, directions, params.size) for c in gallery for pose in poses]
    # The rest-pose perturbations of F_S: jittered shape latents seen from every camera.
    jitter = []
    for c in gallery:
        for _ in range(max(1, params.perturbations // params.cameras)):
            shape = {k: float(np.clip(v + rng.normal(0, params.shape_jitter), 0.0, 1.0)) for k, v in c.shape.items()}
            jitter.append((prior_factory, shape, None, directions, params.size))
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(workers) as pool:
        rendered = list(tqdm(pool.imap(_render_job, jobs + jitter, chunksize=1), total=len(jobs) + len(jitter),
                             desc="synthesising silhouettes", unit="mesh", disable=not progress))
    N, M, K = len(gallery), len(poses), len(directions)
    templates = np.stack(rendered[: len(jobs)]).reshape(N, M, K, params.size, params.size)
    jittered = np.stack(rendered[len(jobs):]) if jitter else np.zeros((0, K, params.size, params.size), np.uint8)
    synth_s = time.perf_counter() - started
    pairs = RectanglePairs.random(params.features, params.size, np.random.default_rng(params.seed + 1))
    # One feature matrix for both sets, binned once: F_A and F_C read its first rows (a view) and
    # F_S all of it, so the paper's sizes (137,500 x 12,000 float32, 6.6 GB) are held once, not
    # copied for F_S, and only until their 1.65 GB of bin codes exist.
    all_imgs = np.concatenate([templates.reshape(-1, params.size, params.size),
                               jittered.reshape(-1, params.size, params.size)])
    X_all = features(integral_images(all_imgs.astype(np.float32) / 255.0, np.float32), pairs)
    del all_imgs
    fp = ForestParams(n_trees=params.trees, max_depth=params.depth, seed=params.seed)
    # Binned once for the three forests (F_A and F_C take the first rows): binning the paper's
    # 137,500 x 12,000 features took some 110 s a forest.
    binned = BinnedFeatures.of(X_all, fp.n_bins, fp.seed)
    n_samples = len(X_all)
    del X_all
    X = binned.head(N * M * K)
    label = np.indices((N, M, K)).reshape(3, -1)
    jitter_class = np.repeat(np.repeat(np.arange(N), max(1, params.perturbations // params.cameras)), K) \
        if len(jittered) else np.zeros(0, int)
    # Pi from mean mesh distances between what each label stands for.
    rest = [np.asarray(prior.mesh(c.shape, None, origin="centre").vertices) for c in gallery]
    mean_shape = {k: float(np.mean([c.shape[k] for c in gallery])) for k in gallery[0].shape}
    pose_meshes = [np.asarray(prior.mesh(mean_shape, prior.pose(*p), origin="centre").vertices) for p in poses]
    R = look_at_rotation(-directions)
    base = np.asarray(prior.mesh(mean_shape, None, origin="centre").vertices)
    camera_views = [base @ Rk for Rk in R]  # the rest mesh in each camera's frame
    D_S, D_A, D_C = (_mean_vertex_distances(v) for v in (rest, pose_meshes, camera_views))
    forest_progress = bool(progress)
    F_S = RandomForest.fit(binned, np.concatenate([label[0], jitter_class]), fp,
                           Pi=similarity_weights(D_S, _sigma(D_S)), workers=workers, progress=forest_progress)
    F_A = RandomForest.fit(X, label[1], fp, Pi=similarity_weights(D_A, _sigma(D_A)), workers=workers,
                           progress=forest_progress)
    F_C = RandomForest.fit(X, label[2], fp, Pi=similarity_weights(D_C, _sigma(D_C)), workers=workers,
                           progress=forest_progress)
    manifest = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "created_by": f"fd_active_recog {__version__}",
        "prior": prior_name,
        "classes": [{"name": c.name, "shape": c.shape} for c in gallery],
        "poses": [list(p) for p in poses],
        "params": asdict(params),
        "mesh_distances": {"shape": D_S.tolist()},
        "training_silhouettes": int(n_samples),
        "synthesis_seconds": round(synth_s, 3),
        "seconds": round(time.perf_counter() - started, 3),
    }
    return ClassModel(manifest, pairs, F_S, F_A, F_C, templates, directions)


def params_from(doc: Mapping | None) -> ClassTrainingParams:
    """Checked training parameters from a mapping (a CLASSES.yaml's `training:` block)."""
    return params_from_mapping(ClassTrainingParams, dict(doc or {}), "classes.training")
