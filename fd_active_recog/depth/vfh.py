"""VFH and CVFH (B): global descriptors of a view, as PCL 1.13 computes them.

VFH (308 bins) is four 45-bin histograms of the pair features between the cloud's centroid
(with the mean normal) and every point, then 128 bins of the cosine between each normal and
the direction from the centroid to the viewpoint. Three quirks of PCL 1.13 are kept so that
histograms compare with PCL's bin for bin: it bins f2 and f3 (cosines) with the angle formula
(f + pi) / 2pi, so they fill only the middle third of their bins; by default it leaves the
distance histogram f4 empty; and with its own centroid the viewpoint cosines come out shrunk
(see `vfh_histogram`). CVFH is VFH about each smooth region: points of low curvature grown
into regions whose neighbouring normals differ by less than an angle, each region's centroid
and mean normal taking the centroid's place, with the distance histogram filled and
normalised by the largest distance to that centroid, and bins left as counts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cloud import Neighbourhoods, estimate_normals
from .neighbour_kernel import smooth_components
from .pair_kernel import vfh_counts

VFH_BINS = 308
_FEATURE_BINS = 45
_VIEWPOINT_BINS = 128


@dataclass(frozen=True)
class CvfhParams:
    """pcl::CVFHEstimation's parameters; PCL's defaults assume a 5 mm voxel grid (leaf 0.005)."""

    eps_angle: float = 0.125  # radians between neighbouring normals inside a region
    curvature: float = 0.03  # points above this curvature are edges or noise
    cluster_tolerance: float = 0.015  # metres
    min_points: int = 50
    radius_normals: float = 0.015  # metres, normals re-estimated on the smooth points

    @classmethod
    def for_leaf(cls, leaf: float) -> CvfhParams:
        """PCL's defaults scaled from its 5 mm leaf to `leaf`."""
        return cls(cluster_tolerance=3 * leaf, radius_normals=3 * leaf)


def vfh_histogram(
    points: np.ndarray,
    normals: np.ndarray,
    viewpoint: np.ndarray = np.zeros(3),  # noqa: B008 - read-only default
    centroid: np.ndarray | None = None,
    centroid_normal: np.ndarray | None = None,
    normalize_bins: bool = True,
    size_component: bool = False,
    normalize_distances: bool = False,
) -> np.ndarray:
    """VFH (308,) of a cloud about its centroid, or a given centroid and normal (pcl::VFHEstimation)."""
    n = len(points)
    if not (np.isfinite(points).all() and np.isfinite(normals).all()):
        raise ValueError("VFH needs finite points and normals")  # the kernel indexes its bins unchecked
    c = points.mean(axis=0) if centroid is None else np.asarray(centroid, float)
    cn = normals.mean(axis=0) if centroid_normal is None else np.asarray(centroid_normal, float)
    d = np.asarray(viewpoint, float) - c
    # PCL normalises viewpoint - centroid as a 4-vector; its own centroid (compute3DCentroid)
    # carries w = 1, a given one w = 0, so with its own the cosine comes out shrunk by
    # |d| / sqrt(|d|^2 + 1). Kept, for bin-for-bin agreement.
    d /= np.sqrt(d @ d + (1.0 if centroid is None else 0.0))
    counts = np.zeros(VFH_BINS, np.int64)
    size_mode = (2 if normalize_distances else 1) if size_component else 0
    vfh_counts(np.ascontiguousarray(points, np.float64), np.ascontiguousarray(normals, np.float64),
               np.ascontiguousarray(c), np.ascontiguousarray(cn, np.float64), d, size_mode, counts)
    hist = counts.astype(np.float64)
    # Scaled after counting, as PCL's increments of 100 / (n - 1) and 100 / n come out.
    hist[:4 * _FEATURE_BINS] *= 100.0 / (n - 1) if normalize_bins else 1.0
    hist[4 * _FEATURE_BINS:] *= 100.0 / n if normalize_bins else 1.0
    return hist


def smooth_regions(points: np.ndarray, curvature: np.ndarray, params: CvfhParams,
                   viewpoint: np.ndarray = np.zeros(3),  # noqa: B008 - read-only default
                   neighbourhoods: Neighbourhoods | None = None) -> tuple[np.ndarray, list[np.ndarray]]:
    """CVFH's smooth points with their re-estimated normals, and its regions (index arrays into
    them, ordered by their first point): the connected parts of the graph joining neighbours
    within the tolerance whose normals differ by less than eps_angle, which is what PCL's
    seeded region growing (extractEuclideanClustersSmooth) finds."""
    keep = curvature <= params.curvature
    smooth = points[keep]
    if len(smooth) < params.min_points:
        return smooth, []
    # The cloud's own neighbourhoods at the tolerance, when given, restricted to the smooth points.
    nb = (neighbourhoods.subset(keep) if neighbourhoods is not None
          else Neighbourhoods.of(smooth, params.cluster_tolerance, by_distance=False))
    # PCL's defaults search both at three leaves: one neighbourhood serves both then.
    same = params.radius_normals == params.cluster_tolerance
    normals, _ = estimate_normals(smooth, params.radius_normals, viewpoint, neighbourhoods=nb if same else None)
    labels = smooth_components(normals, nb.start, nb.index, float(params.eps_angle))
    order = np.argsort(labels, kind="stable")  # each region's points in index order
    sizes = np.bincount(labels)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    # Components are numbered by their first point, so the regions come out in that order.
    regions = [order[starts[k]:starts[k + 1]] for k in np.nonzero(sizes >= params.min_points)[0]]
    return np.column_stack([smooth, normals]), regions


def cvfh_histograms(points: np.ndarray, normals: np.ndarray, curvature: np.ndarray,
                    params: CvfhParams, neighbourhoods: Neighbourhoods | None = None) -> np.ndarray:
    """CVFH (R, 308): one VFH of the whole cloud about each smooth region (pcl::CVFHEstimation);
    one VFH about the cloud's centroid when no region is large enough. As in PCL 1.13, the
    viewpoint is the sensor at the origin of the cloud's frame (PCL's setViewPoint does not
    reach the inner VFH), so clouds must be in the camera frame. `neighbourhoods`, when given,
    are the points' radius neighbourhoods at the cluster tolerance (saves a search)."""
    origin = np.zeros(3)
    smooth, regions = smooth_regions(points, curvature, params, origin, neighbourhoods)
    common = dict(viewpoint=origin, normalize_bins=False, size_component=True, normalize_distances=True)
    if not regions:
        return vfh_histogram(points, normals, centroid=points.mean(axis=0), **common)[None]
    out = []
    for r in regions:
        mean_normal = smooth[r, 3:].mean(axis=0)
        mean_normal /= np.linalg.norm(mean_normal)
        out.append(vfh_histogram(points, normals, centroid=smooth[r, :3].mean(axis=0),
                                 centroid_normal=mean_normal, **common))
    return np.stack(out)
