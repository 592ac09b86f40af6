"""The depth part of a database (B): every database view rendered as depth and described.

Rows follow the silhouette database's rows (object x viewpoint), so that a hypothesis (object +
view) reads its predicted depth signatures with the same row index. CVFH gives several
signatures per view; every descriptor is stored as a flat (signatures, bins) array with the
database row of each signature beside it. Each row also keeps the metric size of its cloud
(`cloud_size`: RMS distance of the points from their centroid): the descriptors are
scale-invariant by construction, and depth, unlike a silhouette, knows how large a thing is.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..config import params_from_mapping
from ..errors import ConfigError, FdError
from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import make_transform
from ..objects.models import ObjectModel
from ..objects.render import render_model_depth
from .cloud import CloudSettings, OrientedCloud, cloud_from_depth
from .descriptors import DescribeParams, Descriptor, view_signatures
from .distances import Distance

DEFAULT_DESCRIPTORS = ("fpfh", "shot", "vfh", "cvfh")  # PFH is O(n k^2): bench only unless asked


@dataclass(frozen=True)
class DepthSettings:
    """How database views are turned into depth signatures, and how the cue matches them."""

    descriptors: tuple[str, ...] = DEFAULT_DESCRIPTORS
    match_descriptor: str = "cvfh"  # what the cue ranks and scores by (paper B: the most stable)
    distance: str = "l1"  # CVFH + L1 is paper B's best pair on model-vs-test views
    cloud: CloudSettings = field(default_factory=CloudSettings)

    def __post_init__(self) -> None:
        try:
            for d in (*self.descriptors, self.match_descriptor):
                Descriptor(d)
            Distance(self.distance)
        except ValueError as exc:
            raise ConfigError(f"depth settings: {exc}") from None
        if self.match_descriptor not in self.descriptors:
            raise ConfigError(f"depth.match_descriptor {self.match_descriptor!r} is not among the stored "
                              f"descriptors {list(self.descriptors)}")

    def describe_params(self, cloud: OrientedCloud) -> DescribeParams:
        """Radii for one cloud (they scale with its voxel leaf)."""
        return DescribeParams.for_cloud(cloud, self.cloud.feature_radius)

    def to_json(self) -> dict:
        """JSON-ready form (a database manifest's `depth.settings`)."""
        out = asdict(self)
        out["descriptors"] = list(self.descriptors)
        return out

    @classmethod
    def from_mapping(cls, doc: dict | None, where: str = "depth") -> DepthSettings:
        """Checked settings from a config block or a manifest."""
        doc = dict(doc or {})
        if "descriptors" in doc:
            doc["descriptors"] = tuple(doc["descriptors"])
        return params_from_mapping(cls, doc, where,
                                   cloud=lambda d: params_from_mapping(CloudSettings, d, f"{where}.cloud"))


def cloud_size(cloud: OrientedCloud) -> float:
    """RMS distance of the cloud's points from their centroid, metres (does not depend on the
    camera's distance, unlike anything measured in the image)."""
    return float(np.sqrt(((cloud.points - cloud.points.mean(axis=0)) ** 2).sum(axis=1).mean()))


def signatures_of(cloud: OrientedCloud, settings: DepthSettings) -> dict[str, np.ndarray]:
    """Every stored descriptor's signatures of one view, and its cloud's size under "size"."""
    params = settings.describe_params(cloud)
    from scipy.spatial import cKDTree

    tree = cKDTree(cloud.points)
    out = {d: view_signatures(cloud, d, params, tree).astype(np.float32) for d in settings.descriptors}
    out["size"] = np.float32(cloud_size(cloud))
    return out


def object_depth_views(model: ObjectModel, R_obj_cam: np.ndarray, camera: CameraIntrinsics, distance: float,
                       settings: DepthSettings) -> list[dict[str, np.ndarray] | None]:
    """Signatures of the model seen from each camera rotation at `distance` (None: no usable depth)."""
    out: list[dict[str, np.ndarray] | None] = []
    for R in R_obj_cam:
        depth = render_model_depth(model.vertices, model.faces, make_transform(R.T, [0.0, 0.0, distance]), camera)
        try:
            out.append(signatures_of(cloud_from_depth(depth, camera, settings=settings.cloud), settings))
        except FdError:
            out.append(None)
    return out


@dataclass
class DepthViews:
    """Depth signatures of a database's rows, per descriptor."""

    settings: DepthSettings
    signatures: dict[str, np.ndarray]  # descriptor -> (S, bins) float32
    rows: dict[str, np.ndarray]  # descriptor -> (S,) database row of each signature
    size: np.ndarray  # (rows,) float32 metres, each row's cloud size; NaN where the row has no depth

    @classmethod
    def assemble(cls, per_row: list[dict[str, np.ndarray] | None], settings: DepthSettings) -> DepthViews:
        """From each database row's signatures (None where the row has no depth)."""
        signatures, rows = {}, {}
        for d in settings.descriptors:
            parts = [(i, s[d]) for i, s in enumerate(per_row) if s is not None]
            bins = Descriptor(d).bins
            signatures[d] = np.concatenate([p for _, p in parts]) if parts else np.zeros((0, bins), np.float32)
            rows[d] = (np.concatenate([np.full(len(p), i, np.int64) for i, p in parts]) if parts
                       else np.zeros(0, np.int64))
        size = np.array([np.nan if s is None else float(s["size"]) for s in per_row], np.float32)
        return cls(settings, signatures, rows, size)

    def reordered(self, order: np.ndarray) -> DepthViews:
        """The same signatures for database rows renumbered by `order` (new row k = old row order[k])."""
        new_of_old = np.empty(len(order), np.int64)
        new_of_old[order] = np.arange(len(order))
        rows = {d: new_of_old[r] for d, r in self.rows.items()}
        perm = {d: np.argsort(r, kind="stable") for d, r in rows.items()}
        return DepthViews(self.settings, {d: s[perm[d]] for d, s in self.signatures.items()},
                          {d: rows[d][perm[d]] for d in rows}, self.size[order])

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays a database file stores."""
        out = {"depth_size": self.size}
        for d in self.settings.descriptors:
            out[f"depth_{d}"] = self.signatures[d]
            out[f"depth_{d}_row"] = self.rows[d]
        return out

    @classmethod
    def from_arrays(cls, settings: DepthSettings, arrays: dict[str, np.ndarray], n_rows: int) -> DepthViews:
        """Read back and check what `arrays` wrote; a problem is a ValueError naming the array."""
        signatures, rows = {}, {}
        for d in settings.descriptors:
            s, r = arrays[f"depth_{d}"], arrays[f"depth_{d}_row"]
            if s.ndim != 2 or s.shape[1] != Descriptor(d).bins or not np.isfinite(s).all():
                raise ValueError(f"depth_{d} has shape {s.shape} or non-finite values")
            if r.shape != (len(s),) or (len(r) and (r.min() < 0 or r.max() >= n_rows or (np.diff(r) < 0).any())):
                raise ValueError(f"depth_{d}_row does not index the database's {n_rows} rows in order")
            signatures[d], rows[d] = s, r.astype(np.int64)
        size = arrays["depth_size"]
        if size.shape != (n_rows,) or not ((size > 0) | np.isnan(size)).all():
            raise ValueError(f"depth_size has shape {size.shape} or non-positive values (want {n_rows} sizes)")
        return cls(settings, signatures, rows, size.astype(np.float32))

    @staticmethod
    def array_names(settings: DepthSettings) -> list[str]:
        """Names of the arrays a file must hold for these settings."""
        return ["depth_size", *(n for d in settings.descriptors for n in (f"depth_{d}", f"depth_{d}_row"))]
