"""2D shape baselines of method C (paper 002 section 4.2): shape contexts, inner-distance shape contexts, HoSC.

Contour sampling. `contour_points` samples n points evenly by arc length along the longest outer contour
of a silhouette (cv2.findContours, CHAIN_APPROX_NONE), in contour order, as (x, y).

Shape context (Belongie, Malik & Puzicha, PAMI 2002). For each point p_i the histogram of the other N - 1
points in log-polar bins around it:

    h_i(b) = #{ j != i : (log r_ij, theta_ij) in bin b },   r_ij = ||p_j - p_i|| / mean_{k != l} ||p_l - p_k||,
    theta_ij = atan2(p_j - p_i) in [0, 2 pi),

n_radial rings with edges log-spaced from r_inner = 1/8 to r_outer = 2 (in units of the mean distance: scale
invariant) times n_angular equal sectors; bin b = ring * n_angular + sector. Points nearer than r_inner fall
in the innermost ring and points farther than r_outer in the outermost one, so each row counts all N - 1
other points (rows sum to N - 1; normalise=True divides by N - 1 so that rows sum to 1).

Inner-distance shape context (Ling & Jacobs, PAMI 2007). The same histograms with r_ij the *inner distance*
(length of the shortest path between p_i and p_j inside the silhouette) and theta_ij the *inner angle*, the
direction of the first segment of that path (Ling & Jacobs measure it from the contour tangent at p_i:
relative=True). The paths are found on the visibility graph of the sampled points: an edge (length
||p_i - p_j||) joins two points when the segment between them lies in the silhouette (tested at samples at
most one pixel apart, on the mask dilated by `tolerance` pixels so that chords grazing a pixelated boundary
still count) and consecutive contour points are always joined; then all-pairs Dijkstra
(scipy.sparse.csgraph.shortest_path).

Histogram of shape contexts (Agarwal & Triggs, PAMI 2006; the paper's HoSC-chi^2 baseline). A k-means
codebook (k = 100 in the paper) of shape contexts; a silhouette is the normalised histogram of its shape
contexts over the codewords (hard or Gaussian-soft votes), compared with the chi^2 distance

    chi^2(h, g) = 1/2 sum_k (h_k - g_k)^2 / (h_k + g_k)     (terms with h_k + g_k = 0 count 0).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.cluster.vq import kmeans2
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from ..errors import ConfigError, ImageError

# The most segment samples one visibility test holds at once (32 MiB of float64 pairs).
_CHUNK_SAMPLES = 1 << 21


def _binary_mask(mask: np.ndarray) -> np.ndarray:
    """The mask as a uint8 0/1 image; raises ImageError if it is not 2-D or has no foreground."""
    m = np.asarray(mask)
    if m.ndim != 2 or m.size == 0:
        raise ImageError(f"a silhouette mask must be a non-empty 2-D array, got shape {m.shape}")
    m = np.ascontiguousarray(m != 0, dtype=np.uint8)
    if not m.any():
        raise ImageError("the silhouette mask is empty (no foreground pixel): it has no contour to sample")
    return m


def _points(points: np.ndarray) -> np.ndarray:
    """Points as an (N, 2) float64 array with N >= 2."""
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 2 or len(P) < 2:
        raise ConfigError(f"points must be an (N, 2) array with N >= 2, got shape {P.shape}")
    if not np.isfinite(P).all():
        raise ConfigError("points must be finite")
    return P


def contour_points(mask: np.ndarray, n: int = 100) -> np.ndarray:
    """n points (x, y) spaced evenly by arc length along the longest outer contour of the silhouette."""
    if int(n) != n or n < 2:
        raise ConfigError(f"the number of contour samples must be a whole number >= 2, got {n!r}")
    m = _binary_mask(mask)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(contours, key=len).reshape(-1, 2).astype(np.float64)
    closed = np.vstack([c, c[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    if s[-1] == 0:  # a single pixel
        return np.repeat(c[:1], n, axis=0)
    t = np.arange(n) * (s[-1] / n)
    return np.column_stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])])


def log_polar_histograms(dist: np.ndarray, angles: np.ndarray, n_radial: int = 5, n_angular: int = 12,
                         r_inner: float = 0.125, r_outer: float = 2.0, normalise: bool = False) -> np.ndarray:
    """(N, n_radial n_angular) log-polar histograms of r_ij = dist_ij / mean dist and theta_ij (Belongie eq. 1)."""
    if int(n_radial) != n_radial or n_radial < 1 or int(n_angular) != n_angular or n_angular < 1:
        raise ConfigError(f"bin counts must be whole numbers >= 1, got {n_radial!r} x {n_angular!r}")
    if not 0 < r_inner < r_outer:
        raise ConfigError(f"the radii must satisfy 0 < r_inner < r_outer, got {r_inner!r}, {r_outer!r}")
    D = np.asarray(dist, dtype=np.float64)
    T = np.asarray(angles, dtype=np.float64)
    N = D.shape[0]
    if D.shape != (N, N) or T.shape != (N, N) or N < 2:
        raise ConfigError(f"distances and angles must be (N, N) with N >= 2, got {D.shape} and {T.shape}")
    off = ~np.eye(N, dtype=bool)
    finite = D[off][np.isfinite(D[off])]
    mean = finite.mean() if finite.size else 0.0
    if not mean > 0:
        raise ImageError("the contour points all coincide: their shape context is undefined")
    edges = np.geomspace(r_inner, r_outer, n_radial + 1)
    ring = np.searchsorted(edges[1:-1], D / mean, side="right")  # clamped to 0 .. n_radial - 1; inf -> outermost
    sector = np.floor(np.mod(T, 2 * np.pi) * (n_angular / (2 * np.pi))).astype(np.int64) % n_angular
    nb = n_radial * n_angular
    flat = (np.arange(N)[:, None] * nb + ring * n_angular + sector)[off]
    H = np.bincount(flat, minlength=N * nb).reshape(N, nb).astype(np.float64)
    return H / (N - 1) if normalise else H


def shape_contexts(points: np.ndarray, n_radial: int = 5, n_angular: int = 12, r_inner: float = 0.125,
                   r_outer: float = 2.0, normalise: bool = False) -> np.ndarray:
    """Shape contexts (N, n_radial n_angular) of contour points: log-polar histograms (Belongie et al. 2002)."""
    P = _points(points)
    d = P[None, :, :] - P[:, None, :]  # d[i, j] = p_j - p_i
    dist = np.hypot(d[..., 0], d[..., 1])
    theta = np.arctan2(d[..., 1], d[..., 0])
    return log_polar_histograms(dist, theta, n_radial, n_angular, r_inner, r_outer, normalise)


def visibility(points: np.ndarray, mask: np.ndarray, tolerance: int = 1) -> np.ndarray:
    """(N, N) bool: the segment p_i p_j lies inside the mask (dilated by `tolerance` px), sampled <= 1 px apart."""
    P = _points(points)
    m = _binary_mask(mask)
    if int(tolerance) != tolerance or tolerance < 0:
        raise ConfigError(f"the visibility tolerance must be a whole number of pixels >= 0, got {tolerance!r}")
    if tolerance:
        m = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * tolerance + 1, 2 * tolerance + 1)))
    H, W = m.shape
    N = len(P)
    i, j = np.triu_indices(N, 1)
    seg = P[j] - P[i]
    S = int(np.ceil(np.hypot(seg[:, 0], seg[:, 1]).max())) + 2  # samples per segment: <= 1 px apart
    t = np.linspace(0.0, 1.0, S)
    ok = np.empty(len(i), dtype=bool)
    chunk = max(1, _CHUNK_SAMPLES // S)
    for a in range(0, len(i), chunk):
        b = min(a + chunk, len(i))
        q = P[i[a:b], None, :] + t[None, :, None] * seg[a:b, None, :]  # (pairs, S, 2)
        x, y = np.rint(q[..., 0]).astype(np.int64), np.rint(q[..., 1]).astype(np.int64)
        inside = (x >= 0) & (x < W) & (y >= 0) & (y < H)
        val = m[np.clip(y, 0, H - 1), np.clip(x, 0, W - 1)].astype(bool) & inside
        ok[a:b] = val.all(axis=1)
    V = np.zeros((N, N), dtype=bool)
    V[i, j] = ok
    V |= V.T
    return V


def inner_distances(points: np.ndarray, mask: np.ndarray, tolerance: int = 1,
                    closed: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Inner distances (N, N) (shortest paths in the visibility graph) and first-step directions (Ling & Jacobs)."""
    P = _points(points)
    N = len(P)
    V = visibility(P, mask, tolerance)
    if closed:  # consecutive contour samples are joined by the contour itself
        k = np.arange(N)
        V[k, (k + 1) % N] = V[(k + 1) % N, k] = True
    np.fill_diagonal(V, False)
    i, j = np.nonzero(np.triu(V))
    w = np.maximum(np.linalg.norm(P[j] - P[i], axis=1), 1e-12)  # an explicit 0 would read as "no edge"
    graph = coo_matrix((w, (i, j)), shape=(N, N)).tocsr()
    dist, pred = shortest_path(graph, method="D", directed=False, return_predecessors=True)
    # pred[j, i] is the node before i on the path j -> i, i.e. the first step from i towards j.
    first = pred.T.copy()
    reach = first >= 0
    first[~reach] = np.broadcast_to(np.arange(N)[:, None], (N, N))[~reach]  # unreachable or i == j: no step
    step = P[first] - P[:, None, :]
    angle = np.arctan2(step[..., 1], step[..., 0])
    np.fill_diagonal(dist, 0.0)
    return dist, angle


def contour_tangents(points: np.ndarray) -> np.ndarray:
    """Tangent directions atan2(p_{i+1} - p_{i-1}) of a closed, ordered contour, in (-pi, pi]."""
    P = _points(points)
    t = np.roll(P, -1, axis=0) - np.roll(P, 1, axis=0)
    return np.arctan2(t[:, 1], t[:, 0])


def inner_distance_shape_contexts(points: np.ndarray, mask: np.ndarray, n_radial: int = 5, n_angular: int = 12,
                                  r_inner: float = 0.125, r_outer: float = 2.0, relative: bool = False,
                                  normalise: bool = False, tolerance: int = 1) -> np.ndarray:
    """IDSC (N, n_radial n_angular): log-polar histograms of inner distance and inner angle (Ling & Jacobs 2007)."""
    P = _points(points)
    dist, angle = inner_distances(P, mask, tolerance)
    if relative:  # Ling & Jacobs: the inner angle is measured from the contour tangent at p_i
        angle = angle - contour_tangents(P)[:, None]
    return log_polar_histograms(dist, angle, n_radial, n_angular, r_inner, r_outer, normalise)


def chi2_distance(h: np.ndarray, g: np.ndarray) -> float | np.ndarray:
    """chi^2(h, g) = 1/2 sum_k (h_k - g_k)^2 / (h_k + g_k) over the last axis (Agarwal & Triggs HoSC)."""
    a = np.asarray(h, dtype=np.float64)
    b = np.asarray(g, dtype=np.float64)
    s = a + b
    num = (a - b) ** 2
    out = 0.5 * np.sum(np.divide(num, s, out=np.zeros(np.broadcast_shapes(a.shape, b.shape)), where=s > 0), axis=-1)
    return float(out) if np.ndim(out) == 0 else out


@dataclass(frozen=True)
class Codebook:
    """A k-means codebook of descriptors (k, d) for bag-of-words histograms (HoSC, Agarwal & Triggs)."""

    centres: np.ndarray  # (k, d) float64

    @property
    def k(self) -> int:
        """Number of codewords."""
        return int(self.centres.shape[0])

    @classmethod
    def fit(cls, descriptors: np.ndarray, k: int = 100, seed: int = 0, iterations: int = 20) -> Codebook:
        """k-means (scipy kmeans2, k-means++ start, seeded: deterministic) codebook of (n, d) descriptors."""
        X = np.asarray(descriptors, dtype=np.float64)
        if X.ndim != 2 or not np.isfinite(X).all():
            raise ConfigError(f"descriptors must be a finite (n, d) array, got shape {X.shape}")
        if int(k) != k or not 1 <= k <= len(X):
            raise ConfigError(f"the codebook size must be a whole number in [1, {len(X)}] (the descriptors), got {k!r}")
        with warnings.catch_warnings():  # an emptied cluster keeps its previous centre
            warnings.simplefilter("ignore", UserWarning)
            centres, _ = kmeans2(X, int(k), iter=iterations, minit="++", rng=np.random.default_rng(seed))
        return cls(centres=centres)

    def _check(self, descriptors: np.ndarray) -> np.ndarray:
        """Descriptors as an (n, d) float64 array matching the codebook."""
        X = np.asarray(descriptors, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.centres.shape[1] or len(X) == 0:
            raise ConfigError(f"descriptors must be (n >= 1, {self.centres.shape[1]}), got shape {X.shape}")
        return X

    def _sq_distances(self, X: np.ndarray) -> np.ndarray:
        """Squared distances (n, k) from descriptors to codewords."""
        C = self.centres
        d2 = (X * X).sum(1)[:, None] - 2.0 * X @ C.T + (C * C).sum(1)[None, :]
        return np.maximum(d2, 0.0)

    def assign(self, descriptors: np.ndarray) -> np.ndarray:
        """Index (n,) of the nearest codeword of each descriptor."""
        return np.argmin(self._sq_distances(self._check(descriptors)), axis=1)

    def histogram(self, descriptors: np.ndarray, soft: float | None = None) -> np.ndarray:
        """Bag-of-words histogram (k,) summing to 1: hard votes, or Gaussian votes exp(-d^2 / 2 soft^2) (HoSC)."""
        X = self._check(descriptors)
        if soft is None:
            h = np.bincount(self.assign(X), minlength=self.k).astype(np.float64)
        else:
            if not soft > 0:
                raise ConfigError(f"the soft-vote width must be > 0, got {soft!r}")
            logw = -self._sq_distances(X) / (2.0 * soft**2)
            w = np.exp(logw - logw.max(axis=1, keepdims=True))
            h = (w / w.sum(axis=1, keepdims=True)).sum(axis=0)
        return h / h.sum()
