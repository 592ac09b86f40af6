"""Object models: meshes loaded from files or generated primitives, scaled and centred."""

from __future__ import annotations

import hashlib
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from ..config import read_yaml
from ..errors import ConfigError, DatabaseError, FdError, MeshError
from .silhouette_mesh import SilhouetteMesh

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".dae", ".glb", ".gltf")
UP_AXES = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # +y -> +z
    "x": np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),  # +x -> +z
    "-z": np.diag([1.0, -1, -1]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "-x": np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
}


@dataclass
class ObjectModel:
    """One known object: its mesh in the recognition frame (centre at the origin), and provenance.

    `centre` is where the recognition frame's origin lies in the object's own frame (the mesh
    file's frame after the configured scale and up-axis), so T_cam_obj = T_cam_centred @ T(-centre).
    """

    name: str
    vertices: np.ndarray  # (V, 3), metres, centred
    faces: np.ndarray  # (F, 3)
    centre: np.ndarray  # (3,)
    source: str
    mesh_hash: str
    spec: dict = field(default_factory=dict)  # config entry that rebuilds this model
    closed: bool = False  # watertight with outward faces: its silhouette is that of its front faces

    @property
    def radius(self) -> float:
        """Radius of the bounding sphere about the centre."""
        return float(np.linalg.norm(self.vertices, axis=1).max())

    @property
    def extents(self) -> np.ndarray:
        """Axis-aligned size in metres."""
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)

    @cached_property
    def silhouette_mesh(self) -> SilhouetteMesh:
        """The centred mesh prepared for silhouette renders (welded, edges indexed), built once."""
        return SilhouetteMesh.of(self.vertices, self.faces, True if self.closed else None)

    def prepare_renders(self) -> None:
        """Build the silhouette mesh and its search copy now (up to about a second at 80k faces),
        and load the compiled renderer, so that no recognition step pays for them."""
        for mesh in {id(m): m for m in (self.silhouette_mesh, self.silhouette_mesh.search_mesh)}.values():
            mesh.warm_up()

    def trimesh(self) -> trimesh.Trimesh:
        """The centred mesh as a trimesh object."""
        return trimesh.Trimesh(self.vertices, self.faces, process=False)


def pybullet_data_path() -> Path:
    """Folder of the meshes bundled with pybullet."""
    import pybullet_data

    return Path(pybullet_data.getDataPath())


def resolve_mesh_path(spec: str, base: Path | None = None) -> Path:
    """Mesh path from a config string: `pybullet_data://rel/path`, absolute, or relative to `base`."""
    if spec.startswith("pybullet_data://"):
        return pybullet_data_path() / spec[len("pybullet_data://") :]
    p = Path(spec).expanduser()
    if not p.is_absolute() and base is not None:
        p = base / p
    return p


def load_trimesh(path: Path) -> trimesh.Trimesh:
    """Triangles of a mesh file (any format trimesh reads); MeshError when there are none."""
    if not path.is_file():
        raise MeshError(f"mesh file not found: {path}")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"{path}: unsupported mesh format (use one of {', '.join(MESH_SUFFIXES)})")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for bad files
        raise MeshError(f"cannot read mesh {path}: {exc}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{path} holds no triangles")
    return mesh


def _positive_length(value, what: str, kind: str = "length in metres") -> float:
    try:
        length = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be a {kind}, got {value!r}") from None
    if not (np.isfinite(length) and length > 0):
        raise ConfigError(f"{what} must be a positive {kind}, got {value!r}")
    return length


def _point_list(value, what: str) -> np.ndarray:
    try:
        points = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be a list of [x, y, z] points in metres, got {value!r}") from None
    if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
        raise ConfigError(f"{what} must be a list of [x, y, z] points in metres, got {value!r}")
    return points


def _hull(points: np.ndarray) -> trimesh.Trimesh:
    """The convex hull of points spanning a volume (closed, outward faces)."""
    centred = points - points.mean(axis=0)
    if len(points) < 4 or np.linalg.matrix_rank(centred, tol=1e-9) < 3:
        raise ConfigError("primitive 'hull' needs at least four points that span a volume")
    return trimesh.convex.convex_hull(points)


def _compound(parts) -> trimesh.Trimesh:
    """Sub-primitives, each moved by its `offset` (metres) after turning by `rotate_deg` (x, y, z
    Euler angles, degrees); each part is closed, so their union's silhouette is that of their
    front faces, and parts may touch or overlap."""
    if not isinstance(parts, list) or not parts:
        raise ConfigError(f"primitive 'compound' needs a non-empty list of parts, got {parts!r}")
    meshes = []
    for k, part in enumerate(parts):
        if not isinstance(part, dict) or "type" not in part:
            raise ConfigError(f"compound part {k} must be a mapping with a 'type', got {part!r}")
        spec = dict(part)
        kind = spec.pop("type")
        offset = _point_list([spec.pop("offset", [0.0, 0.0, 0.0])], f"compound part {k} offset")[0]
        angles = _point_list([spec.pop("rotate_deg", [0.0, 0.0, 0.0])], f"compound part {k} rotate_deg")[0]
        if kind == "compound":
            raise ConfigError(f"compound part {k}: parts cannot be compounds themselves")
        mesh = make_primitive(str(kind), **spec)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", angles, degrees=True).as_matrix()
        T[:3, 3] = offset
        meshes.append(mesh.apply_transform(T))
    return trimesh.util.concatenate(meshes)


def make_primitive(kind: str, **dims: float) -> trimesh.Trimesh:
    """Paper B's primitives (cone, cube, cylinder, triangular prism, sphere), dimensions in metres,
    and parts built from them: `hull` (the convex hull of `points`) and `compound` (a list of
    `parts`, each a primitive with an `offset` and `rotate_deg`)."""
    if kind == "hull":
        if set(dims) != {"points"}:
            raise ConfigError(f"primitive 'hull' takes only 'points', got {sorted(dims)}")
        return _hull(_point_list(dims["points"], "primitive 'hull' points"))
    if kind == "compound":
        if set(dims) != {"parts"}:
            raise ConfigError(f"primitive 'compound' takes only 'parts', got {sorted(dims)}")
        return _compound(dims["parts"])
    for key, value in dims.items():
        if key == "extents":
            if not isinstance(value, list | tuple) or len(value) != 3:
                raise ConfigError(f"primitive {kind!r}: extents must be three lengths, got {value!r}")
            dims[key] = [_positive_length(v, f"primitive {kind!r} extents") for v in value]
        else:
            dims[key] = _positive_length(value, f"primitive {kind!r} {key}")
    try:
        if kind == "cone":
            mesh = trimesh.creation.cone(radius=dims["radius"], height=dims["height"], sections=64)
        elif kind in ("cube", "box"):
            size = dims.get("size")
            extents = [size] * 3 if size is not None else dims["extents"]
            mesh = trimesh.creation.box(extents=extents)
        elif kind == "cylinder":
            mesh = trimesh.creation.cylinder(radius=dims["radius"], height=dims["height"], sections=64)
        elif kind == "sphere":
            mesh = trimesh.creation.icosphere(subdivisions=4, radius=dims["radius"])
        elif kind in ("triangular_prism", "prism"):
            side, length = dims["side"], dims["length"]
            tri = np.array([[0.0, 0.0], [side, 0.0], [side / 2, side * np.sqrt(3) / 2]])
            mesh = trimesh.creation.extrude_triangulation(tri, np.array([[0, 1, 2]]), length)
        else:
            raise ConfigError(f"unknown primitive {kind!r} (cone, cube, cylinder, triangular_prism, sphere, hull, "
                              "compound)")
    except KeyError as exc:
        raise ConfigError(f"primitive {kind!r} needs dimension {exc}") from None
    return mesh


def _centre_of_mass(mesh: trimesh.Trimesh) -> np.ndarray:
    # Open meshes have no volume: fall back to the area-weighted surface centroid.
    if mesh.is_watertight and mesh.volume > 1e-12:
        return np.asarray(mesh.center_mass, dtype=float)
    areas = mesh.area_faces
    return (mesh.triangles_center * areas[:, None]).sum(axis=0) / areas.sum()


def mesh_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    """SHA-256 of the final geometry, so any change of file, scale or axis is detected."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def build_model(
    name: str,
    mesh: trimesh.Trimesh,
    source: str,
    scale: float | None = None,
    size: float | None = None,
    up_axis: str = "z",
    spec: dict | None = None,
) -> ObjectModel:
    """Scale (factor, or longest extent `size` in metres), turn `up_axis` onto +z, centre the mesh."""
    if up_axis not in UP_AXES:
        raise ConfigError(f"{name}: up_axis must be one of {', '.join(UP_AXES)}, got {up_axis!r}")
    vertices = np.asarray(mesh.vertices, dtype=np.float64) @ UP_AXES[up_axis].T
    if not np.isfinite(vertices).all():
        raise MeshError(f"{name}: mesh has non-finite vertices ({source})")
    if size is not None:
        size = _positive_length(size, f"{name}: size")
        extent = float((vertices.max(axis=0) - vertices.min(axis=0)).max())
        if extent <= 0:
            raise MeshError(f"{name}: mesh has zero extent")
        scale = size / extent
    if scale is not None:
        vertices = vertices * _positive_length(scale, f"{name}: scale", "number")
    faces = np.asarray(mesh.faces, dtype=np.int64)
    scaled = trimesh.Trimesh(vertices, faces, process=False)
    if scaled.area <= 0:
        raise MeshError(f"{name}: mesh has zero surface area")
    centre = _centre_of_mass(scaled)
    closed = bool(scaled.is_watertight and scaled.is_winding_consistent and scaled.volume > 0)
    return ObjectModel(name, vertices - centre, faces, centre, source, mesh_hash(vertices, faces), dict(spec or {}),
                       closed)


def load_mesh_model(path: str | Path, scale: float | None = None, up_axis: str = "z") -> ObjectModel:
    """Model from a mesh file in metres, named by its file stem."""
    p = Path(path)
    spec = {"name": p.stem, "mesh": str(p.resolve()), "scale": scale, "up_axis": up_axis}
    return build_model(p.stem, load_trimesh(p), str(p), scale=scale, up_axis=up_axis, spec=spec)


def model_from_entry(entry: dict, base: Path) -> ObjectModel:
    """Model from one `objects` entry of a config (mesh paths relative to `base`)."""
    if not isinstance(entry, dict) or "name" not in entry:
        raise ConfigError(f"each object needs a 'name': {entry!r}")
    name = str(entry["name"])
    spec = dict(entry)
    if "mesh" in spec and not str(spec["mesh"]).startswith("pybullet_data://"):
        spec["mesh"] = str(resolve_mesh_path(str(spec["mesh"]), base).resolve())
    common = {
        "scale": entry.get("scale"),
        "size": entry.get("size"),
        "up_axis": str(entry.get("up_axis", "z")),
        "spec": spec,
    }
    if "primitive" in entry:
        if not isinstance(entry["primitive"], dict):
            raise ConfigError(f"{name}: primitive must be a mapping such as {{type: cube, size: 0.1}}")
        prim = dict(entry["primitive"])
        kind = prim.pop("type", None)
        if kind is None:
            raise ConfigError(f"{name}: primitive needs a 'type'")
        mesh = make_primitive(str(kind), **prim)
        return build_model(name, mesh, f"primitive:{kind}", **common)
    if "mesh" in entry:
        path = resolve_mesh_path(str(entry["mesh"]), base)
        return build_model(name, load_trimesh(path), str(entry["mesh"]), **common)
    raise ConfigError(f"{name}: give either 'mesh' or 'primitive'")


def load_objects_config(path: str | Path) -> tuple[list[ObjectModel], dict]:
    """Models listed in an objects YAML file, and its optional `database` settings block."""
    p = Path(path)
    doc = read_yaml(p, ConfigError, "objects config")
    if not isinstance(doc, dict) or not isinstance(doc.get("objects"), list) or not doc["objects"]:
        raise ConfigError(f"{p}: expected a mapping with a non-empty 'objects' list")
    models = [model_from_entry(e, p.parent) for e in doc["objects"]]
    names = [m.name for m in models]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ConfigError(f"{p}: duplicate object names {dupes}")
    return models, dict(doc.get("database") or {})


def model_from_manifest_entry(o: dict) -> ObjectModel:
    """Rebuild one object model from its database manifest entry, checking its name and mesh hash."""
    if not o.get("spec"):
        raise DatabaseError(f"database does not record how to rebuild object {o.get('name')!r}")
    model = model_from_entry(o["spec"], Path("/"))
    if model.name != o.get("name"):
        raise DatabaseError(f"object {o.get('name')!r} is rebuilt under another name, {model.name!r}")
    if model.mesh_hash != o.get("mesh_hash"):
        raise DatabaseError(f"mesh of {o['name']!r} ({o.get('source', 'unknown source')}) changed since the "
                            "database was built (or the database does not record its hash)")
    return model


class OnMissing(StrEnum):
    """What `rebuild_models` does with an object whose mesh cannot be rebuilt."""

    RAISE = "raise"  # the first such object is an error
    WARN = "warn"  # None in its place, and one warning naming every such object
    SKIP = "skip"  # None in its place, silently


def warn_on_stderr(message: str) -> None:
    """The command line's warning format: one line on stderr."""
    print(f"fd-active-recog: warning: {message}", file=sys.stderr)


def rebuild_models(manifest: dict, on_missing: OnMissing = OnMissing.RAISE,
                   warn: Callable[[str], None] = warn_on_stderr,
                   consequence: str = "work that needs it goes on without its mesh") -> list[ObjectModel | None]:
    """The meshes a database records, in database order (mesh hashes checked), each rebuilt once.

    With `on_missing` WARN or SKIP an object that cannot be rebuilt (a mesh moved or changed)
    leaves None in its place, so that only the work that needs that object does without it; WARN
    then passes one message, naming every such object and ending with `consequence`, to `warn`.
    """
    models: list[ObjectModel | None] = []
    problems = []
    for entry in manifest["objects"]:
        try:
            models.append(model_from_manifest_entry(entry))
        except FdError as exc:
            if on_missing == OnMissing.RAISE:
                raise
            models.append(None)
            problems.append(str(exc))
    if problems and on_missing == OnMissing.WARN:
        warn(f"{'; '.join(problems)}; {consequence}")
    return models
