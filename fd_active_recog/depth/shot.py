"""SHOT (Tombari et al. 2010) as PCL 1.13's pcl::SHOTEstimation<PointNormal, PointNormal, SHOT352> computes it.

Every point of the cloud is a feature point and the search surface is the whole cloud (no keypoints). Points
are (N, 3) metres; normals (N, 3) unit, used as given (not re-estimated); a `tree` passed in must be a cKDTree
over `points` in the same order (it is rebuilt without them where some points are not finite).

Local reference frame (SHOTLocalReferenceFrameEstimation::getLocalRF, its radius the search radius): the
covariance of the neighbours' offsets weighted by (radius - distance), neighbours coincident with the point
left out; x is the eigenvector of the largest eigenvalue, z that of the smallest, each turned to the side
where most neighbours lie (offset . axis >= 0); on an exact tie the five neighbours around the median
distance (FLANN's order: distance, then index) vote with offset . axis > 0, three keeping the sign.
y = z x x, so the frame is right-handed.

Histogram (SHOTEstimationBase::interpolateSingleChannel): 32 volumes (8 azimuth sectors x 2 elevations x
2 radial shells split at radius / 2) of 11 bins over the cosine between the neighbour's normal and the
frame's z axis; bin distance = (1 + cos) * 10 / 2 and the own bin is its nearest integer 0..10. PCL's
"quadrilinear interpolation" is a sum, not a product: each of cosine, radius, inclination and azimuth gives
1 - |t| to the own bin and |t| to the next volume along that dimension only (the spatial ones in the own
cosine bin), so a neighbour votes up to 4 in all. Kept as PCL has it: the cosine neighbour wraps modulo 10,
so a bin distance in (9, 9.5) sends its share to bin 0 (cos = -1) rather than bin 10; the outer quarter of the
radius, the inner quarter and the polar caps (within 45 degrees of +-z) keep 1 - |t| and pass nothing on.
Neighbours at distance 0 or with a non-finite normal are skipped. Rows are L2-normalised.

NaN rows, as PCL writes NaN descriptors and frames: a point with fewer than 5 neighbours within the radius
that are not coincident with it (its frame cannot be computed), a non-finite point (PCL's kd-tree leaves it
out, so it is no one's neighbour either), and a point whose every neighbour was skipped (0 / 0).

Precision, as PCL has it where it decides something discrete: points and normals are rounded to float32
(PointNormal); offsets are float32 differences; neighbours are those whose float32 squared distance, summed
((dx^2 + dy^2) + dz^2 as FLANN's L2_Simple does), is strictly below float32(radius^2), and those distances
give the weights and the tie-break order; the frame is stored in float32 with y = z x x in float32, and the
cosine and the offset's x, y, z in the frame are float32 dot products summed as Eigen's SSE Vector4f dot
does, (a0 b0 + a2 b2) + a1 b1. So on a planar patch, where the frame's sign and each neighbour's elevation are
decided by rounding, the result is PCL's. The covariance, its eigenvectors and the interpolation weights are
float64 (PCL: double, and float32 sums of the bins). Differences from PCL remain where the two eigensolvers'
last bits decide (an offset exactly orthogonal to an axis, as in a view with an exact mirror symmetry, or two
equal eigenvalues) and, at float32 rounding level, at a bin or sector boundary.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

SHOT_BINS = 352
_SHAPE_BINS = 10  # nr_shape_bins_
_VOLUME_BINS = _SHAPE_BINS + 1  # each of the 32 volumes holds nr_shape_bins_ + 1 bins
_VOLUMES = 32  # nr_grid_sector_ = maxAngularSectors_
_MIN_NEIGHBOURS = 5
_CHUNK = 8192  # feature points per block, to bound the memory of the neighbour pairs

# PCL's literals (shot.hpp), parsed to the same doubles as the C++ compiler does.
_RAD_45 = 0.78539816339744830961566084581988
_RAD_90 = 1.5707963267948966192313216916398
_RAD_135 = 2.3561944901923449288469825374596
_RAD_PI_7_8 = 2.7488935718910690836548129603691

_F32_EPS = float(np.finfo(np.float32).eps)


class _Pairs(NamedTuple):
    """Directed neighbour pairs of a block of feature points, as PCL's radius search finds them."""

    own: np.ndarray  # feature point, relative to the block's first
    other: np.ndarray  # neighbour (any point of the cloud)
    dx: np.ndarray  # float32 offset neighbour - point (Eigen's Vector4f difference), by axis
    dy: np.ndarray
    dz: np.ndarray
    d2: np.ndarray  # float32 squared distance, as FLANN's L2_Simple sums it

    def select(self, keep: np.ndarray) -> _Pairs:
        """The pairs where keep is true."""
        return self if keep.all() else _Pairs(*(a[keep] for a in self))


def _pairs(p32: np.ndarray, tree: cKDTree, lo: int, hi: int, radius: float, margin: float) -> _Pairs:
    """The PCL neighbours (float32 squared distance strictly below float32(r^2)) of points lo..hi, self excluded."""
    if lo == 0 and hi == tree.n:  # the whole cloud: each unordered pair once, then both directions
        ij = tree.query_pairs(radius + margin, output_type="ndarray")
        first, second = ij[:, 0].astype(np.intp), ij[:, 1].astype(np.intp)
    else:
        found = cKDTree(tree.data[lo:hi]).sparse_distance_matrix(tree, radius + margin, output_type="ndarray")
        first, second = found["i"].astype(np.intp) + lo, found["j"].astype(np.intp)
        distinct = first != second
        first, second = first[distinct], second[distinct]
    dx, dy, dz = (p32[second, k] - p32[first, k] for k in range(3))
    # FLANN's L2_Simple: ((0 + dx^2) + dy^2) + dz^2 in float32 (the sign of the offset does not matter).
    d2 = (dx * dx + dy * dy) + dz * dz
    keep = d2 < np.float32(radius * radius)
    if not keep.all():
        first, second, dx, dy, dz, d2 = (a[keep] for a in (first, second, dx, dy, dz, d2))
    if lo == 0 and hi == tree.n:
        cat = np.concatenate
        return _Pairs(cat([first, second]), cat([second, first]), cat([dx, -dx]), cat([dy, -dy]), cat([dz, -dz]),
                      cat([d2, d2]))
    return _Pairs(first - lo, second, dx, dy, dz, d2)


def _frames(n_own: int, pairs: _Pairs, radius: float) -> np.ndarray:
    """SHOT local reference frames (n_own, 3, 3), rows x, y, z, of one block (getLocalRF)."""
    frames = np.full((n_own, 3, 3), np.nan)
    # PCL leaves out neighbours coincident with the point (and the point itself, which _pairs never lists).
    pairs = pairs.select((pairs.dx != 0) | (pairs.dy != 0) | (pairs.dz != 0))
    o = pairs.own
    count = np.bincount(o, minlength=n_own)
    ok = count >= _MIN_NEIGHBOURS
    if not ok.any():
        return frames
    v = [c.astype(np.float64) for c in (pairs.dx, pairs.dy, pairs.dz)]
    w = radius - np.sqrt(pairs.d2.astype(np.float64))
    w_sum = np.bincount(o, weights=w, minlength=n_own)
    cov = np.empty((n_own, 3, 3))
    for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
        s = np.bincount(o, weights=w * (v[a] * v[b]), minlength=n_own)
        cov[:, a, b] = s
        cov[:, b, a] = s
    good = np.flatnonzero(ok)
    evals, evecs = np.linalg.eigh(cov[good] / w_sum[good, None, None])  # ascending, as Eigen's solver
    finite = np.isfinite(evals).all(axis=1) & np.isfinite(evecs).all(axis=(1, 2))
    good, evecs = good[finite], evecs[finite]
    valid = np.zeros(n_own, dtype=bool)
    valid[good] = True
    for row, col in ((0, 2), (2, 0)):  # x: the largest eigenvalue's vector, z: the smallest's
        axis = np.zeros((n_own, 3))
        axis[good] = evecs[:, :, col]
        dp = v[0] * axis[o, 0] + v[1] * axis[o, 1] + v[2] * axis[o, 2]
        balance = 2 * np.bincount(o, weights=dp >= 0, minlength=n_own) - count
        flip = valid & (balance < 0)
        tied = valid & (balance == 0)
        if tied.any():
            flip |= tied & (_median_votes(n_own, tied, pairs, dp, count) < _MIN_NEIGHBOURS // 2 + 1)
        axis[flip] *= -1.0
        frames[valid, row] = axis[valid]
    frames[valid, 1] = np.cross(frames[valid, 2], frames[valid, 0])
    return frames


def _median_votes(n_own: int, tied: np.ndarray, pairs: _Pairs, dp: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Per point, how many of the 5 neighbours around the median distance lie strictly on the axis' positive side."""
    idx = np.flatnonzero(tied[pairs.own])
    o = pairs.own[idx]
    idx = idx[np.lexsort((pairs.other[idx], pairs.d2[idx], o))]  # FLANN's sorted order: distance, then index
    o = pairs.own[idx]
    rank = np.arange(len(idx)) - np.searchsorted(o, o, side="left")
    window = np.abs(rank - count[o] // 2) <= _MIN_NEIGHBOURS // 2
    return np.bincount(o[window & (dp[idx] > 0)], minlength=n_own)


def _dot32(a: tuple[np.ndarray, ...], b: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Float32 dot products of (ax, ay, az) with the rows at of b, summed as Eigen's SSE Vector4f dot does:
    (a0 b0 + a2 b2) + (a1 b1 + a3 b3), a3 = 0; as float64."""
    return ((a[0] * b[at, 0] + a[2] * b[at, 2]) + a[1] * b[at, 1]).astype(np.float64)


def _cross32(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise float32 cross product a x b, as Eigen's cross of two Matrix3f rows."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _histograms(frames: np.ndarray, pairs: _Pairs, normals: np.ndarray, radius: float) -> np.ndarray:
    """SHOT histograms (n_own, 352) of one block, NaN where the frame is (interpolateSingleChannel)."""
    n_own = len(frames)
    r1_4, r1_2, r3_4 = radius / 4, radius / 2, (radius * 3) / 4
    valid = np.isfinite(frames[:, 0, 0]) & np.isfinite(frames[:, 1, 0]) & np.isfinite(frames[:, 2, 0])
    normal_ok = np.isfinite(normals).all(axis=1)
    dist = np.sqrt(pairs.d2.astype(np.float64))
    keep = valid[pairs.own] & normal_ok[pairs.other] & ~(dist < 1e-15)
    if not keep.all():
        pairs, dist = pairs.select(keep), dist[keep]
    o = pairs.own
    # PCL's frames are float32 (pcl::ReferenceFrame), y = z x x computed in float32.
    fx32 = frames[:, 0].astype(np.float32)
    fz32 = frames[:, 2].astype(np.float32)
    fy32 = _cross32(fz32, fx32)

    # createBinDistanceShape
    nj = pairs.other
    cos = np.clip(_dot32((normals[nj, 0], normals[nj, 1], normals[nj, 2]), fz32, o), -1.0, 1.0)
    bin_distance = ((1.0 + cos) * _SHAPE_BINS) / 2

    delta = (pairs.dx, pairs.dy, pairs.dz)
    x, y, z = _dot32(delta, fx32, o), _dot32(delta, fy32, o), _dot32(delta, fz32, o)
    for c in (x, y, z):
        c[np.abs(c) < 1e-30] = 0.0

    bit4 = (y > 0) | ((y == 0.0) & (x < 0))
    bit3 = np.where((x > 0) | ((x == 0.0) & (y > 0)), ~bit4, bit4)
    desc = (bit4.astype(np.intp) << 4) + (bit3.astype(np.intp) << 3)
    ax, ay = np.abs(x), np.abs(y)
    desc += 4 * np.where((x * y > 0) | (x == 0.0), ax < ay, ax > ay)
    desc += z > 0
    outer = dist > r1_2
    desc += 2 * outer

    step = np.floor(bin_distance + 0.5).astype(np.intp)
    residual = bin_distance - step
    # Each of the four dimensions votes 1 - |t| for the own volume and, toward its neighbour, |t| (the cosine
    # neighbour modulo nr_shape_bins_; none past the outer / inner radial quarters or the polar caps).
    m = len(o)
    at = np.empty((5, m), dtype=np.intp)
    vote = np.empty((5, m))
    base = o * SHOT_BINS + step
    at[1] = o * SHOT_BINS + desc * _VOLUME_BINS + (step + np.where(residual > 0, 1, _SHAPE_BINS - 1)) % _SHAPE_BINS
    t = np.abs(residual)
    vote[1] = t
    weight = 1.0 - t

    # Radial distance, split at radius / 2.
    rd = (dist - np.where(outer, r3_4, r1_4)) / r1_2
    t = np.abs(rd)
    weight += 1 - t
    at[2] = base + (desc + np.where(outer, -2, 2)) * _VOLUME_BINS
    vote[2] = np.where(outer == (rd <= 0), t, 0.0)  # outer and inside 3/4, or inner and outside 1/4

    # Inclination, split at 90 degrees.
    inclination = np.arccos(np.clip(z / dist, -1.0, 1.0))
    lower = (inclination > _RAD_90) | ((np.abs(inclination - _RAD_90) < 1e-30) & (z <= 0))
    idist = (inclination - np.where(lower, _RAD_135, _RAD_45)) / _RAD_90
    t = np.abs(idist)
    weight += 1 - t
    at[3] = base + (desc + np.where(lower, 1, -1)) * _VOLUME_BINS
    vote[3] = np.where(lower == (idist <= 0), t, 0.0)  # lower and above 135, or upper and below 45 degrees

    # Azimuth, linear between the 8 sectors; skipped for a neighbour on the z axis.
    has_azimuth = (y != 0.0) | (x != 0.0)
    azimuth = np.arctan2(y, x)
    ad = np.clip((azimuth - (-_RAD_PI_7_8 + _RAD_45 * (desc >> 2))) / _RAD_45, -0.5, 0.5)
    t = np.where(has_azimuth, np.abs(ad), 0.0)
    weight += np.where(has_azimuth, 1 - t, 0.0)
    at[4] = base + ((desc + np.where(ad > 0, 4, _VOLUMES - 4)) % _VOLUMES) * _VOLUME_BINS
    vote[4] = t

    at[0] = base + desc * _VOLUME_BINS
    vote[0] = weight
    hist = np.bincount(at.ravel(), weights=vote.ravel(), minlength=n_own * SHOT_BINS)
    hist = hist.astype(np.float64, copy=False).reshape(n_own, SHOT_BINS)  # bincount of nothing is int

    # normalizeHistogram: L2 (0 / 0 = NaN when every neighbour was skipped, as in PCL).
    with np.errstate(invalid="ignore", divide="ignore"):
        hist /= np.sqrt(np.einsum("ij,ij->i", hist, hist))[:, None]
    hist[~valid] = np.nan
    return hist


def _shot(
    points: np.ndarray, normals: np.ndarray | None, radius: float, tree: cKDTree | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Frames (N, 3, 3) and, given normals, histograms (N, 352) of every point of the cloud."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {points.shape}")
    if not radius > 0:
        raise ValueError(f"radius must be positive, got {radius}")
    n = len(points)
    if normals is not None:
        normals = np.asarray(normals, dtype=np.float64)
        if normals.shape != points.shape:
            raise ValueError(f"normals must be {points.shape}, got {normals.shape}")
    frames = np.full((n, 3, 3), np.nan)
    hist = None if normals is None else np.full((n, SHOT_BINS), np.nan)
    finite = np.isfinite(points).all(axis=1)
    sub = np.flatnonzero(finite)
    if len(sub) == 0:
        return frames, hist
    if tree is not None and tree.n != n:
        raise ValueError(f"the tree holds {tree.n} points, the cloud {n}")
    if tree is None or len(sub) < n:  # PCL's kd-tree leaves non-finite points out
        tree = cKDTree(points[sub])
    p32 = points[sub].astype(np.float32)
    n32 = None if normals is None else normals[sub].astype(np.float32)
    # The tree's candidates (float64) must hold every pair whose float32 distance is below the radius: rounding
    # to float32 moves each end by at most sqrt(3) |p| eps / 2, and FLANN's float32 sum errs by a few eps.
    margin = 2.0 * np.sqrt(3.0) * float(np.abs(p32).max()) * _F32_EPS + radius * 1e-6
    sub_frames = np.empty((len(sub), 3, 3))
    sub_hist = None if n32 is None else np.empty((len(sub), SHOT_BINS))
    for lo in range(0, len(sub), _CHUNK):
        hi = min(lo + _CHUNK, len(sub))
        pairs = _pairs(p32, tree, lo, hi, radius, margin)
        sub_frames[lo:hi] = _frames(hi - lo, pairs, radius)
        if sub_hist is not None:
            sub_hist[lo:hi] = _histograms(sub_frames[lo:hi], pairs, n32, radius)
    frames[sub] = sub_frames
    if hist is not None:
        hist[sub] = sub_hist
    return frames, hist


def shot_local_frames(points: np.ndarray, radius: float, tree: cKDTree | None = None) -> np.ndarray:
    """SHOT local reference frames (N, 3, 3) of every point, rows the x, y, z axes; NaN where PCL has none."""
    return _shot(points, None, radius, tree)[0]


def shot_histograms(
    points: np.ndarray, normals: np.ndarray, radius: float, tree: cKDTree | None = None
) -> np.ndarray:
    """SHOT352 descriptors (N, 352) of every point from the given unit normals; unit L2 rows, NaN where PCL's are."""
    return _shot(points, normals, radius, tree)[1]
