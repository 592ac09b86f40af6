"""The silhouette database (A.1): every view of every object, its descriptors and clusters.

File format: one `.npz` archive holding the arrays below plus `manifest`, a UTF-8 JSON
document (format name and version, objects with mesh hashes, render set-up, settings). Files
are written to a temporary name beside the target and moved into place, so a failed or
interrupted build never destroys the previous database.
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import os
import time
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.cluster.vq import kmeans2
from tqdm import tqdm

from .. import __version__
from ..config import params_from_mapping
from ..depth.views import DepthSettings, DepthViews, object_depth_views
from ..errors import ConfigError, DatabaseError, FdError
from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import make_transform
from ..geometry.viewsphere import ViewSphere, make_view_sphere, view_sphere_for_count
from ..io.files import read_npz_manifest, save_npz_atomically
from ..objects.models import ObjectModel, load_objects_config
from .contour import DEFAULT_SAMPLES, contour_from_mask
from .descriptors import fourier_descriptors, kept_indices, modulus_features, select_K

FORMAT_NAME = "fd_active_recog.silhouette.database"
# 2: optional depth signatures (method B) beside the silhouette descriptors.
FORMAT_VERSION = 2
ARRAYS = (
    "directions",
    "neighbours",
    "view_object",
    "view_index",
    "S",
    "centroid",
    "K_view",
    "features",
    "cluster",
    "prototypes",
    "radii",
    "cluster_start",
)


@dataclass(frozen=True)
class BuildSettings:
    """How a database is rendered and reduced."""

    n_samples: int = DEFAULT_SAMPLES
    chi: float = 0.05  # pixels of the render camera
    clusters: int = 50
    distance: float = 0.5  # metres from camera to object centre (at least 2.5 radii)
    image_size: int = 400
    fill: float = 0.45  # bounding-sphere radius over half the image size
    seed: int = 0

    def __post_init__(self) -> None:
        n = self.n_samples
        if n < 16 or n & (n - 1):
            raise ConfigError(f"n_samples must be a power of two >= 16, got {n}")
        if not self.chi > 0:
            raise ConfigError(f"chi must be positive, got {self.chi}")
        if self.clusters < 1:
            raise ConfigError(f"clusters must be >= 1, got {self.clusters}")
        if not self.distance > 0 or self.image_size < 64 or not 0 < self.fill < 1:
            raise ConfigError("distance > 0, image_size >= 64 and 0 < fill < 1 are required")


@dataclass
class Database:
    """In-memory database; arrays are indexed by database view (object x viewpoint), sorted by cluster."""

    manifest: dict
    directions: np.ndarray  # (V, 3) viewpoint directions of the view sphere
    neighbours: np.ndarray  # (V, M) view-sphere neighbours, -1 padded
    view_object: np.ndarray  # (T,) object index
    view_index: np.ndarray  # (T,) viewpoint index
    S: np.ndarray  # (T, 2K) complex, kept descriptors of centred contours (normalised coords)
    centroid: np.ndarray  # (T,) complex, contour centroid relative to the projected object centre
    K_view: np.ndarray  # (T,) K each view alone needs for chi
    features: np.ndarray  # (T, 3) clustering space
    cluster: np.ndarray  # (T,) cluster of each view (non-decreasing)
    prototypes: np.ndarray  # (C, 3)
    radii: np.ndarray  # (C,)
    cluster_start: np.ndarray  # (C + 1,) slice bounds of each cluster
    depth: DepthViews | None = None  # depth signatures of the same rows, when built with depth
    moduli: np.ndarray = field(init=False, repr=False)  # |S|
    unit_moduli: np.ndarray = field(init=False, repr=False)  # |S| / ||S||, for (8)
    energy: np.ndarray = field(init=False, repr=False)  # S^* S, for (10)
    lookup: np.ndarray = field(init=False, repr=False)  # (n_objects, V) -> database row
    centres: np.ndarray = field(init=False, repr=False)  # (n_objects, 3) model centre in each object's own frame
    distances: np.ndarray = field(init=False, repr=False)  # (n_objects,) render distance, metres

    def __post_init__(self) -> None:
        self.moduli = np.abs(self.S).astype(np.float32)
        self.energy = np.sum(self.moduli.astype(np.float64) ** 2, axis=1)
        if not (self.energy > 0).all():
            raise ValueError(f"{int(np.sum(~(self.energy > 0)))} views have an empty descriptor")
        self.unit_moduli = (self.moduli / np.sqrt(self.energy)[:, None]).astype(np.float32)
        self.lookup = np.full((len(self.object_names), len(self.directions)), -1, dtype=np.int64)
        self.lookup[self.view_object, self.view_index] = np.arange(len(self.view_object))
        self.centres = np.array([o["centre"] for o in self.manifest["objects"]], dtype=float).reshape(-1, 3)
        self.distances = np.array([o["distance"] for o in self.manifest["objects"]], dtype=float)

    @property
    def object_names(self) -> list[str]:
        """Object names in index order."""
        return [o["name"] for o in self.manifest["objects"]]

    @property
    def n_samples(self) -> int:
        """Contour samples N."""
        return int(self.manifest["settings"]["n_samples"])

    @property
    def K(self) -> int:
        """Kept coefficients per end of the spectrum."""
        return int(self.manifest["K"])

    @property
    def k_index(self) -> np.ndarray:
        """Frequencies of the kept coefficients."""
        return kept_indices(self.n_samples, self.K)

    @functools.cached_property
    def sphere(self) -> ViewSphere:
        """The view sphere the database was rendered from (also the planner's candidate views)."""
        return sphere_from_manifest(self.manifest)

    def predicted_rows(self, objects: np.ndarray, R_world_obj: np.ndarray, directions_world: np.ndarray) -> np.ndarray:
        """Row each (object, rotation) predicts from each world viewing direction: the nearest
        database viewpoint, (H, V); -1 where the object lacks that view."""
        d_obj = np.einsum("hji,vj->hvi", R_world_obj, directions_world)  # R^T d
        view = np.argmax(d_obj @ self.directions.T, axis=2)
        return self.lookup[np.asarray(objects)[:, None], view]

    def rows_around(self, objects: np.ndarray, views: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each viewpoint with its view-sphere neighbours (H, M+1, -1 padded) and their rows of
        the objects (-1 where missing): the database being discrete, a view's match is sought there."""
        around = np.concatenate([views[:, None], self.neighbours[views]], axis=1)
        rows = np.where(around >= 0, self.lookup[np.asarray(objects)[:, None], np.maximum(around, 0)], -1)
        return around, rows

    def view_rotations(self) -> np.ndarray:
        """R_obj_cam (V, 3, 3) of the render cameras."""
        from ..geometry.frames import look_at_rotation

        return look_at_rotation(-self.directions)

    def save(self, path: str | Path) -> None:
        """Write atomically: temporary file in the same folder, then rename over the target."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: getattr(self, name) for name in ARRAYS}
        if self.depth is not None:
            arrays.update(self.depth.arrays())
        arrays["manifest"] = np.frombuffer(json.dumps(self.manifest).encode(), dtype=np.uint8)
        save_npz_atomically(target, arrays)


def is_database_file(path: str | Path) -> bool:
    """True for a file that holds a database (an .npz archive with a manifest), whatever its name."""
    try:
        with zipfile.ZipFile(path) as z:
            return "manifest.npy" in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def load_database(path: str | Path) -> Database:
    """Read and validate a database file; any problem is a DatabaseError naming the file."""
    p = Path(path)
    if p.is_dir():
        raise DatabaseError(f"{p} is a folder, not a database file")
    if not p.is_file():
        raise DatabaseError(f"database not found: {p} (build one with 'fd-active-recog build-db')")
    try:
        with np.load(p, allow_pickle=False) as npz:
            manifest = read_npz_manifest(npz, p, DatabaseError, "database", FORMAT_NAME, FORMAT_VERSION,
                                         "rebuild it with 'fd-active-recog build-db'")
            depth_settings = _depth_settings(p, manifest)
            wanted = [*ARRAYS, *(DepthViews.array_names(depth_settings) if depth_settings else [])]
            missing = [a for a in wanted if a not in npz.files]
            if missing:
                raise DatabaseError(f"{p} is incomplete: missing {missing}")
            arrays = {a: npz[a] for a in wanted}
    except DatabaseError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise DatabaseError(f"{p} is corrupt or not a database: {exc}") from None
    _check_consistency(p, manifest, arrays)
    try:
        depth = (DepthViews.from_arrays(depth_settings, arrays, len(arrays["view_object"]))
                 if depth_settings else None)
        return Database(manifest=manifest, depth=depth, **{a: arrays[a] for a in ARRAYS})
    except (ValueError, IndexError, TypeError) as exc:
        raise DatabaseError(f"{p} is corrupt: {exc}") from None


def _depth_settings(p: Path, manifest: dict) -> DepthSettings | None:
    """The depth settings a manifest records (None: a silhouette-only database)."""
    block = manifest.get("depth")
    if block is None:
        return None
    try:
        return DepthSettings.from_mapping(block["settings"], "depth")
    except (FdError, KeyError, TypeError) as exc:
        raise DatabaseError(f"{p} has an unreadable depth block: {exc}") from None


def _check_consistency(p: Path, manifest: dict, a: dict) -> None:
    """Every shape, index and manifest entry recognition relies on, so that a damaged file fails
    here with a DatabaseError rather than later inside the matching."""
    problem = None
    try:
        objects = manifest["objects"]
        t = len(a["view_object"])
        v = len(a["directions"])
        c = len(a["prototypes"])
        n = int(manifest["settings"]["n_samples"])
        K = int(manifest["K"])
        for o in objects:
            float(o["distance"]), str(o["name"])
            if np.asarray(o["centre"], dtype=float).shape != (3,):
                problem = f"object {o['name']!r} has no 3-D centre"
        checks = {
            "objects": isinstance(objects, list) and len(objects) > 0,
            "K": 1 <= K < n // 2,
            "S": a["S"].shape == (t, 2 * K) and bool(np.isfinite(a["S"]).all()),
            "centroid": a["centroid"].shape == (t,),
            "features": a["features"].shape == (t, 3),
            "cluster": a["cluster"].shape == (t,) and bool(((a["cluster"] >= 0) & (a["cluster"] < c)).all()),
            "view_index": a["view_index"].shape == (t,) and bool(((a["view_index"] >= 0)
                                                                   & (a["view_index"] < v)).all()),
            "view_object": bool(((a["view_object"] >= 0) & (a["view_object"] < len(objects))).all()),
            "K_view": a["K_view"].shape == (t,),
            "directions": a["directions"].ndim == 2 and a["directions"].shape[1] == 3,
            "neighbours": a["neighbours"].ndim == 2 and len(a["neighbours"]) == v
            and bool(((a["neighbours"] >= -1) & (a["neighbours"] < v)).all()),
            "prototypes": a["prototypes"].shape == (c, 3) and c > 0,
            "radii": a["radii"].shape == (c,),
            "cluster_start": a["cluster_start"].shape == (c + 1,) and int(a["cluster_start"][0]) == 0
            and int(a["cluster_start"][-1]) == t and bool((np.diff(a["cluster_start"]) >= 0).all()),
        }
    except KeyError as exc:
        raise DatabaseError(f"{p} is corrupt: its manifest lacks {exc.args[0]!r}") from None
    except (TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
        raise DatabaseError(f"{p} has an inconsistent manifest or arrays: {exc}") from None
    bad = [name for name, ok in checks.items() if not ok]
    if problem or bad:
        raise DatabaseError(f"{p} is corrupt: {problem or 'bad ' + ', '.join(bad)}")


def render_setup(model: ObjectModel, settings: BuildSettings) -> tuple[CameraIntrinsics, float]:
    """Database render camera and distance for one object (object fills `fill` of the image)."""
    r = model.radius
    d = max(settings.distance, 2.5 * r)
    half = settings.image_size / 2.0
    f = settings.fill * half * np.sqrt(d * d - r * r) / r
    c = (settings.image_size - 1) / 2.0
    cam = CameraIntrinsics(settings.image_size, settings.image_size, f, f, c, c, "plumb_bob", (0.0,) * 5)
    return cam, d


def _object_views(model: ObjectModel, sphere: ViewSphere, settings: BuildSettings,
                  depth: DepthSettings | None = None) -> dict:
    t0 = time.perf_counter()
    cam, d = render_setup(model, settings)
    R_obj_cam = sphere.camera_rotations()
    depth_views = object_depth_views(model, R_obj_cam, cam, d, depth) if depth else None
    n = settings.n_samples
    Z, valid = [], []
    for R in R_obj_cam:
        T_cam_obj = make_transform(R.T, [0.0, 0.0, d])
        mask = model.silhouette_mesh.render(T_cam_obj, cam).full()
        contour = contour_from_mask(mask, n, min_area_px=16)
        if not contour.usable:
            valid.append(False)
            Z.append(np.zeros(n, complex))
            continue
        valid.append(True)
        Z.append(fourier_descriptors(cam.normalize(contour.points)))
    Z = np.asarray(Z)
    valid = np.asarray(valid)
    return {"Z": Z, "valid": valid, "camera": cam, "distance": d, "depth": depth_views,
            "seconds": time.perf_counter() - t0}


def _object_rows(index: int, model: ObjectModel, out: dict, settings: BuildSettings) -> dict:
    """One object's valid views as database rows, with its manifest entry."""
    idx = np.nonzero(out["valid"])[0]
    if len(idx) == 0:
        raise ConfigError(f"{model.name}: no view produced a silhouette (is the mesh flat or empty?)")
    Z = out["Z"][idx]
    cam = out["camera"]
    n = settings.n_samples
    return {
        "Z": Z,
        "object": np.full(len(idx), index, dtype=np.int32),
        "view": idx.astype(np.int32),
        "depth": [out["depth"][i] for i in idx] if out["depth"] is not None else None,
        "K": select_K(np.where(np.arange(n) == 0, 0, Z), settings.chi, scale=cam.fx),
        "manifest": {
            "name": model.name,
            "source": model.source,
            "mesh_hash": model.mesh_hash,
            "spec": model.spec,
            "centre": model.centre.tolist(),
            "radius": model.radius,
            "extents": model.extents.tolist(),
            "distance": out["distance"],
            "camera": cam.to_dict(),
            "invalid_views": int((~out["valid"]).sum()),
            "views_without_depth": (sum(out["depth"][i] is None for i in idx) if out["depth"] is not None else None),
            "build_seconds": out["seconds"],
        },
    }


def cluster_views(
    features: np.ndarray, clusters: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """k-means on the 3-modulus features: view order by cluster, labels, prototypes, radii, slices."""
    # k-means++ needs at least as many distinct points as clusters (symmetric objects repeat views).
    n_clusters = min(clusters, len(np.unique(features.round(12), axis=0)))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="One of the clusters is empty")  # dropped below
        prototypes, labels = kmeans2(features, n_clusters, minit="++", seed=seed)
    # Drop empty clusters and renumber so that clusters are contiguous slices.
    used = np.unique(labels)
    prototypes = prototypes[used]
    labels = np.searchsorted(used, labels)
    order = np.argsort(labels, kind="stable")
    labels = labels[order]
    dist = np.linalg.norm(features[order] - prototypes[labels], axis=1)
    radii = np.zeros(len(prototypes))
    np.maximum.at(radii, labels, dist)
    cluster_start = np.searchsorted(labels, np.arange(len(prototypes) + 1))
    return order, labels, prototypes, radii, cluster_start


def recluster(db: Database, clusters: int, seed: int = 0) -> Database:
    """The same database with its views clustered anew into `clusters` k-means clusters."""
    order, labels, prototypes, radii, cluster_start = cluster_views(db.features, clusters, seed)
    manifest = json.loads(json.dumps(db.manifest))
    manifest["settings"].update(clusters=clusters, seed=seed)
    return Database(
        manifest=manifest,
        directions=db.directions,
        neighbours=db.neighbours,
        view_object=db.view_object[order],
        view_index=db.view_index[order],
        S=db.S[order],
        centroid=db.centroid[order],
        K_view=db.K_view[order],
        features=db.features[order],
        cluster=labels.astype(np.int32),
        prototypes=prototypes,
        radii=radii,
        cluster_start=cluster_start.astype(np.int64),
        depth=db.depth.reordered(order) if db.depth is not None else None,
    )


def build_database(
    models: list[ObjectModel],
    sphere: ViewSphere,
    settings: BuildSettings = BuildSettings(),
    progress: bool = True,
    workers: int = 1,
    depth: DepthSettings | None = None,
) -> Database:
    """Render every viewpoint of every model and build descriptors and clusters (`workers`
    processes); with `depth`, a depth view of every viewpoint and its signatures too (B)."""
    if not models:
        raise ConfigError("no objects to build a database from")
    names = [m.name for m in models]
    if len(set(names)) != len(names):
        raise ConfigError(f"object names must be unique, got {names}")
    n = settings.n_samples
    started = time.perf_counter()
    render = functools.partial(_object_views, sphere=sphere, settings=settings, depth=depth)
    pool = multiprocessing.get_context("fork").Pool(workers) if workers > 1 else None
    try:
        views = pool.imap(render, models) if pool else map(render, models)
        bar = tqdm(views, total=len(models), desc="rendering views", unit="object", disable=not progress)
        per_object = [_object_rows(i, m, out, settings) for i, (m, out) in enumerate(zip(models, bar, strict=False))]
    finally:
        if pool:
            pool.terminate()
    objects = [r["manifest"] for r in per_object]
    Z = np.concatenate([r["Z"] for r in per_object])
    K_view = np.concatenate([r["K"] for r in per_object])
    K = int(min(K_view.max(), n // 2 - 1))
    idx = kept_indices(n, K)
    S = Z[:, idx].astype(np.complex64)
    centroid = Z[:, 0] / n
    view_object = np.concatenate([r["object"] for r in per_object])
    view_index = np.concatenate([r["view"] for r in per_object])
    features = modulus_features(np.abs(S).astype(np.float64))
    order, labels, prototypes, radii, cluster_start = cluster_views(features, settings.clusters, settings.seed)
    manifest = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "created_by": f"fd_active_recog {__version__}",
        "created_unix": time.time(),
        "objects": objects,
        "view_sphere": {"subdivisions": sphere.subdivisions, "placement": sphere.placement, "views": len(sphere)},
        "settings": settings.__dict__,
        "K": K,
        "depth": {"settings": depth.to_json()} if depth else None,
        "build_seconds": time.perf_counter() - started,
    }
    depth_views = (DepthViews.assemble([s for r in per_object for s in r["depth"]], depth).reordered(order)
                   if depth else None)
    return Database(
        manifest=manifest,
        directions=sphere.directions,
        neighbours=sphere.neighbours,
        view_object=view_object[order],
        view_index=view_index[order],
        S=S[order],
        centroid=centroid[order],
        K_view=K_view[order].astype(np.int32),
        features=features[order],
        cluster=labels.astype(np.int32),
        prototypes=prototypes,
        radii=radii,
        cluster_start=cluster_start.astype(np.int64),
        depth=depth_views,
    )


def sphere_from_manifest(manifest: dict) -> ViewSphere:
    """Rebuild the view sphere a database was made with."""
    vs = manifest["view_sphere"]
    return make_view_sphere(int(vs["subdivisions"]), str(vs["placement"]))


def config_views(defaults: dict) -> int:
    """The `views` of an objects config's `database` block (320 when absent)."""
    views = defaults.get("views", 320)
    if isinstance(views, bool) or not isinstance(views, int) or views < 1:
        raise ConfigError(f"database.views must be a positive whole number, got {views!r}")
    return views


def settings_from(defaults: dict, overrides: dict | None = None) -> BuildSettings:
    """Build settings of an objects config's `database` block, with the non-None `overrides` on top."""
    merged = {**defaults, **{k: v for k, v in (overrides or {}).items() if v is not None}}
    merged.pop("views", None)
    return params_from_mapping(BuildSettings, merged, "database")


def load_or_build(config: str | Path, out: Path, views: int | None = None, progress: bool = True) -> Database:
    """The database of an objects config at `out`, rebuilt only when the objects or settings changed."""
    models, defaults = load_objects_config(config)
    views = views or config_views(defaults)
    settings = settings_from(defaults)
    if out.is_file():
        try:
            db = load_database(out)
            same = [(o["mesh_hash"], o.get("spec")) for o in db.manifest["objects"]] == [
                (m.mesh_hash, json.loads(json.dumps(m.spec))) for m in models
            ]
            if same and db.manifest["settings"] == settings.__dict__ and len(db.directions) == views:
                return db
        except FdError:
            pass
    db = build_database(models, view_sphere_for_count(views), settings, progress=progress, workers=os.cpu_count() or 1)
    db.save(out)
    return db
