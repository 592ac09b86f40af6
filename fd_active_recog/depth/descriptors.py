"""The five descriptors of paper B behind one call, and a view's signatures for matching.

`describe` gives what PCL gives: one row per point for the local descriptors (PFH, FPFH, SHOT),
one row for VFH, one row per smooth region for CVFH. `view_signatures` is what a database view
stores and a query view is matched with: the global descriptors as they are, and for the local
ones the mean histogram over the view's points. Paper B does not say how its local signatures
were pooled for view-to-view distances; the mean keeps every point (no keypoints, as the paper
requires) and keeps whole-database matching one array operation.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from scipy.spatial import cKDTree

from .cloud import Neighbourhoods, OrientedCloud
from .pfh import FPFH_BINS, PFH_BINS, fpfh_histograms, pfh_histograms
from .vfh import VFH_BINS, CvfhParams, cvfh_histograms, vfh_histogram

SHOT_BINS = 352


class Descriptor(StrEnum):
    """The descriptors of paper B."""

    PFH = "pfh"
    FPFH = "fpfh"
    SHOT = "shot"
    VFH = "vfh"
    CVFH = "cvfh"

    @property
    def bins(self) -> int:
        """Histogram length (PCL's signature size)."""
        return {"pfh": PFH_BINS, "fpfh": FPFH_BINS, "shot": SHOT_BINS, "vfh": VFH_BINS, "cvfh": VFH_BINS}[self.value]

    @property
    def is_local(self) -> bool:
        """One histogram per point (pooled into one per view for matching)."""
        return self in (Descriptor.PFH, Descriptor.FPFH, Descriptor.SHOT)


@dataclass(frozen=True)
class DescribeParams:
    """Radii and CVFH parameters of one description; radii in metres."""

    feature_radius: float
    cvfh: CvfhParams
    viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def for_cloud(cls, cloud: OrientedCloud, feature_radius_leaves: float) -> DescribeParams:
        """Radii that scale with the cloud's voxel leaf."""
        return cls(feature_radius_leaves * cloud.leaf, CvfhParams.for_leaf(cloud.leaf), tuple(cloud.viewpoint))


def describe(cloud: OrientedCloud, descriptor: Descriptor | str, params: DescribeParams,
             tree: cKDTree | None = None) -> np.ndarray:
    """The descriptor's histograms of a cloud as PCL 1.13 computes them: (rows, bins)."""
    descriptor = Descriptor(descriptor)
    P, N = cloud.points, cloud.normals
    vp = np.asarray(params.viewpoint, float)
    if descriptor is Descriptor.VFH:
        return vfh_histogram(P, N, viewpoint=vp)[None]
    if descriptor is Descriptor.CVFH:
        return cvfh_histograms(P, N, cloud.curvature, params.cvfh,
                               cloud.neighbourhoods_at(params.cvfh.cluster_tolerance))
    if descriptor is Descriptor.SHOT:
        from .shot import shot_histograms

        return shot_histograms(P, N, params.feature_radius, tree if tree is not None else cKDTree(P))
    nb = Neighbourhoods.of(P, params.feature_radius, tree)
    return (pfh_histograms if descriptor is Descriptor.PFH else fpfh_histograms)(P, N, nb)


def view_signatures(cloud: OrientedCloud, descriptor: Descriptor | str, params: DescribeParams,
                    tree: cKDTree | None = None) -> np.ndarray:
    """What a view is matched by: (1, bins) for the local descriptors (mean over the points that
    have one) and VFH, (regions, bins) for CVFH."""
    descriptor = Descriptor(descriptor)
    h = describe(cloud, descriptor, params, tree)
    if not descriptor.is_local:
        return h
    defined = np.isfinite(h).all(axis=1)
    return (h[defined].mean(axis=0) if defined.any() else np.zeros(descriptor.bins))[None]
