"""Point clouds of depth views (B): back-projection, voxel grid, outlier removal, neighbourhoods, normals.

The plumbing follows PCL 1.13, the reference implementation paper B used, so that the
descriptors built on it can be checked against PCL on the same points: a voxel grid keeps the
centroid of each occupied voxel (pcl::VoxelGrid), outliers are points whose mean distance to
their k nearest neighbours is above mean + std_mul * std (pcl::StatisticalOutlierRemoval), and a
normal is the eigenvector of the smallest eigenvalue of the neighbourhood's covariance, turned
to the viewpoint, with curvature lambda_0 / (lambda_0 + lambda_1 + lambda_2)
(pcl::NormalEstimation). Radius searches run on a uniform grid in compiled loops
(`neighbour_kernel`), scipy's cKDTree where a grid does not suit and for k-nearest searches
(docs/depth.md says why not Open3D).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial import cKDTree

from ..errors import ImageError
from ..geometry.camera import CameraIntrinsics
from .neighbour_kernel import (
    MAX_DENSE_VOXELS,
    coarsened_side,
    grid_suits,
    knn_mean_distances,
    max_grid_cells,
    neighbourhood_covariances,
    radius_neighbours,
    smallest_eigenpairs,
    voxel_centroids,
)


@dataclass(frozen=True)
class CloudSettings:
    """How a depth view becomes an oriented cloud; radii are in voxel leaves, so that every
    object, large or small, is described at the same relative resolution."""

    voxel_divisions: int = 32  # voxel leaf = cloud diameter / voxel_divisions
    min_leaf: float = 0.001  # metres: below this a leaf finer than sensor noise buys nothing
    outlier_neighbours: int = 16
    outlier_std: float = 2.5
    normal_radius: float = 3.0  # leaves
    feature_radius: float = 5.0  # leaves
    min_points: int = 30  # fewer points after filtering: the view has no usable depth


@dataclass(frozen=True)
class OrientedCloud:
    """Points with unit normals turned to the viewpoint, in the camera's optical frame."""

    points: np.ndarray  # (N, 3) metres
    normals: np.ndarray  # (N, 3)
    curvature: np.ndarray  # (N,)
    leaf: float  # voxel leaf the cloud was reduced with, metres (radii scale with it)
    viewpoint: np.ndarray = field(default_factory=lambda: np.zeros(3))
    # The radius neighbourhoods the normals came from (in search order), kept for the
    # descriptors that search at the same radius (CVFH's regions at PCL's defaults).
    neighbourhoods: Neighbourhoods | None = None
    neighbourhood_radius: float = 0.0

    def __len__(self) -> int:
        return len(self.points)

    def neighbourhoods_at(self, radius: float) -> Neighbourhoods | None:
        """The kept neighbourhoods if they are those of `radius`, else None."""
        return self.neighbourhoods if self.neighbourhoods is not None and radius == self.neighbourhood_radius else None


@dataclass(frozen=True)
class Neighbourhoods:
    """Radius neighbourhoods of every point as one flat list (CSR), each sorted by distance with
    the point itself first, as PCL's sorted radius search returns them."""

    start: np.ndarray  # (N + 1,) slice of each point's neighbours
    index: np.ndarray  # (E,) neighbour indices
    sq_distance: np.ndarray  # (E,) squared distances

    @classmethod
    def of(cls, points: np.ndarray, radius: float, tree: cKDTree | None = None,
           by_distance: bool = True) -> Neighbourhoods:
        """Every point's neighbours within `radius` (inclusive), itself included; `by_distance`
        False leaves each list in the search's order (for sums, which do not care)."""
        if grid_suits(points, radius):
            start, j, d2 = radius_neighbours(np.ascontiguousarray(points, np.float64), float(radius))
            if not by_distance:  # already grouped by point
                return cls(start, j, d2)
            i, d = np.repeat(np.arange(len(points)), np.diff(start)), np.sqrt(d2)
        else:
            tree = tree if tree is not None else cKDTree(points)
            pairs = tree.sparse_distance_matrix(tree, radius, output_type="ndarray")
            i, j, d = pairs["i"], pairs["j"], pairs["v"]
        # By point, then by distance (self first, at 0): one float key, d / radius < 1 being
        # a fraction of one point step; a stable sort keeps exact ties in the search's order.
        key = i + d / (2.0 * radius) if by_distance and radius > 0 else i
        order = np.argsort(key, kind="stable")
        i, j, d = i[order], j[order], d[order]
        start = np.searchsorted(i, np.arange(len(points) + 1))
        return cls(start, j.astype(np.int64), d * d)

    @property
    def counts(self) -> np.ndarray:
        """Neighbours of each point, itself included."""
        return np.diff(self.start)

    @property
    def owner(self) -> np.ndarray:
        """The point each entry belongs to."""
        return np.repeat(np.arange(len(self.start) - 1), self.counts)

    def subset(self, keep: np.ndarray) -> Neighbourhoods:
        """The neighbourhoods of the kept points among themselves, renumbered: a radius search on
        the subset finds the same neighbours (each list keeps this one's order, which may differ
        from the search's, so sums over them may differ in the last bits)."""
        keep = np.asarray(keep, bool)
        if keep.all():
            return self
        renumber = np.cumsum(keep) - 1
        owner = self.owner
        entry = keep[owner] & keep[self.index]
        counts = np.bincount(renumber[owner[entry]], minlength=int(keep.sum()))
        return Neighbourhoods(np.concatenate([[0], np.cumsum(counts)]), renumber[self.index[entry]],
                              self.sq_distance[entry])


def back_project(depth: np.ndarray, camera: CameraIntrinsics, mask: np.ndarray | None = None,
                 stride: int = 1) -> np.ndarray:
    """Points (N, 3) in the optical frame of the valid depth pixels (finite, > 0) inside `mask`,
    every `stride`-th row and column."""
    if depth.shape != (camera.height, camera.width):
        raise ImageError(
            f"depth image is {depth.shape[1]}x{depth.shape[0]} but the camera is {camera.width}x{camera.height}"
        )
    # Only the mask's bounding box and the stride's grid (anchored at pixel 0, 0) are looked at:
    # the same pixels, in the same row-major order, as a scan of the whole image.
    r0, c0, r1, c1 = 0, 0, camera.height, camera.width
    if mask is not None:
        mask = np.asarray(mask).astype(bool)
        if mask.shape != depth.shape:
            raise ImageError(f"the object mask is {mask.shape[1]}x{mask.shape[0]} but the depth image is "
                             f"{depth.shape[1]}x{depth.shape[0]}")
        c0, r0, w, h = cv2.boundingRect(mask.view(np.uint8))
        r1, c1 = r0 + h, c0 + w
    r0, c0 = r0 + (-r0) % stride, c0 + (-c0) % stride
    d = depth[r0:r1:stride, c0:c1:stride]
    valid = np.isfinite(d) & (d > 0)
    if mask is not None:
        valid &= mask[r0:r1:stride, c0:c1:stride]
    rows, cols = np.nonzero(valid)
    z = d[rows, cols].astype(float)
    rows, cols = r0 + stride * rows, c0 + stride * cols
    if camera.has_distortion:
        xy = camera.normalize(np.stack([cols, rows], axis=1).astype(float))
    else:
        xy = np.stack([(cols - camera.cx) / camera.fx, (rows - camera.cy) / camera.fy], axis=1)
    return np.column_stack([xy * z[:, None], z])


def voxel_downsample(points: np.ndarray, leaf: float) -> np.ndarray:
    """Centroid of the points in each occupied voxel of side `leaf` (pcl::VoxelGrid)."""
    if len(points) == 0:
        return points.reshape(0, 3)
    # Dense while the box's cells are not many more than the points (a cloud's 32 leaves across
    # give at most 33^3); a sparse cloud in a huge box takes the sorting path below.
    max_cells = min(MAX_DENSE_VOXELS, max_grid_cells(len(points)))
    centroids, done = voxel_centroids(np.ascontiguousarray(points, np.float64), float(leaf), max_cells)
    if done:
        return centroids
    cells = np.floor(points / leaf).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    key = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]  # one integer per voxel
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    sums = np.stack([np.bincount(inverse, points[:, k], minlength=len(counts)) for k in range(3)], axis=1)
    return sums / counts[:, None]


def remove_outliers(points: np.ndarray, neighbours: int, std_mul: float) -> np.ndarray:
    """Points whose mean distance to their k nearest is at most mean + std_mul * std
    (pcl::StatisticalOutlierRemoval)."""
    if len(points) <= neighbours or neighbours < 1:
        return points
    if np.isfinite(points).all():
        pts = np.ascontiguousarray(points, np.float64)
        mean = knn_mean_distances(pts, int(neighbours), _knn_cell(pts, int(neighbours)))
    else:
        dist, _ = cKDTree(points).query(points, neighbours + 1)
        mean = dist[:, 1:].mean(axis=1)
    return points[mean <= mean.mean() + std_mul * mean.std()]


def _knn_cell(points: np.ndarray, k: int) -> float:
    """A grid cell a little wider than the k-th neighbour is far on a surface through the points
    (any positive cell gives exact answers; this one mostly searches 27 cells a point, and was
    the fastest of 0.5-3 times that distance on a view's 700 points)."""
    extent = np.sort(points.max(axis=0) - points.min(axis=0))
    area = extent[2] * extent[1]
    cell = 1.5 * float(np.sqrt(area * k / (np.pi * len(points)))) if area > 0 else float(extent[2]) * k / len(points)
    return coarsened_side(extent, max(cell, 1e-9 * max(float(extent[2]), 1.0)), len(points))


def estimate_normals(
    points: np.ndarray, radius: float, viewpoint: np.ndarray | None = None, tree: cKDTree | None = None,
    neighbourhoods: Neighbourhoods | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals and curvature from each radius neighbourhood's covariance, turned to the
    viewpoint (pcl::NormalEstimation); NaN where fewer than 3 neighbours. `neighbourhoods`, when
    given, must be those of `radius`."""
    viewpoint = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, float)
    nb = neighbourhoods or Neighbourhoods.of(points, radius, tree, by_distance=False)
    n = nb.counts.astype(float)
    cov = neighbourhood_covariances(np.ascontiguousarray(points, np.float64), nb.start, nb.index)
    normals, smallest, total = smallest_eigenpairs(cov)
    curvature = np.divide(smallest, total, out=np.zeros(len(points)), where=total > 0)
    flip = np.einsum("ij,ij->i", viewpoint - points, normals) < 0
    normals[flip] *= -1.0
    few = n < 3
    normals[few] = np.nan
    curvature[few] = np.nan
    return normals, curvature


def cloud_diameter(points: np.ndarray) -> float:
    """Diagonal of the axis-aligned bounding box."""
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) if len(points) else 0.0


def oriented_cloud(points: np.ndarray, settings: CloudSettings = CloudSettings()) -> OrientedCloud:
    """Raw camera-frame points -> voxel grid, outlier removal, normals (points without a normal dropped)."""
    points = points[np.isfinite(points).all(axis=1)]
    if len(points) < settings.min_points:
        raise ImageError(f"the depth view has {len(points)} valid object points, fewer than {settings.min_points}")
    leaf = max(cloud_diameter(points) / settings.voxel_divisions, settings.min_leaf)
    reduced = remove_outliers(voxel_downsample(points, leaf), settings.outlier_neighbours, settings.outlier_std)
    radius = settings.normal_radius * leaf
    nb = Neighbourhoods.of(reduced, radius, by_distance=False)
    normals, curvature = estimate_normals(reduced, radius, neighbourhoods=nb)
    ok = np.isfinite(normals).all(axis=1)
    if ok.sum() < settings.min_points:
        raise ImageError(f"the depth view has {int(ok.sum())} points with a normal, fewer than {settings.min_points}")
    return OrientedCloud(reduced[ok], normals[ok], curvature[ok], leaf, neighbourhoods=nb.subset(ok),
                         neighbourhood_radius=radius)


def cloud_from_depth(
    depth: np.ndarray, camera: CameraIntrinsics, mask: np.ndarray | None = None,
    settings: CloudSettings = CloudSettings(),
) -> OrientedCloud:
    """The object's oriented cloud from a depth image (metres; NaN or 0 for no return)."""
    if depth.ndim != 2 or depth.dtype.kind != "f":
        raise ImageError(f"a depth image must be 2-D float metres, got {depth.dtype} with shape {depth.shape}")
    return oriented_cloud(back_project(depth, camera, mask, pixel_stride(depth, camera, mask, settings)), settings)


def pixel_stride(depth: np.ndarray, camera: CameraIntrinsics, mask: np.ndarray | None,
                 settings: CloudSettings) -> int:
    """Rows and columns to step so that a voxel leaf still holds about four samples across: the
    voxel grid keeps one centroid per leaf, and a close camera gives dozens of pixels per leaf."""
    coarse = back_project(depth, camera, mask, 4)
    if len(coarse) < settings.min_points:
        return 1
    leaf = max(cloud_diameter(coarse) / settings.voxel_divisions, settings.min_leaf)
    footprint = float(np.median(coarse[:, 2])) / camera.fx  # metres per pixel at the object
    return max(1, int(leaf / (4.0 * footprint)))
