"""Random forests split by the similarity-aware diversity index (method C, paper 002 section 3.2).

A node n with class distribution p_n has the diversity index (paper 002, eq. 8)

    C(n) = p_n^T Pi p_n,    Pi_ij = 1 - exp(-||dV_ij||^2 / sigma^2),

where ||dV_ij|| is the mean mesh distance between classes i and j: mixing two look-alike classes
costs little, mixing two different ones costs nearly 1. With Pi = 1 - I it is the Gini index
1 - sum_i p_i^2. A split (feature d, threshold tau; x_d < tau goes left) is chosen to maximise
dC = C(n) - (n_l C(l) + n_r C(r)) / n, i.e. to minimise the weighted child index

    n_l C(l) + n_r C(r) = c_l^T Pi c_l / n_l + c_r^T Pi c_r / n_r        (c: class counts).

Split search (histogram, LightGBM style, with the random forest's feature sampling):
- every feature is cut once, before training, into at most `n_bins` (<= 256) quantile bins
  (`fit_bins`: midpoints between order statistics of up to 65,536 rows; a feature with fewer
  distinct values gets the midpoints between all of them, so the search is then exact);
- each tree grows on a bootstrap sample (or a sub-sample without replacement), level by level;
- at every node, `max_features` features are drawn without replacement (default sqrt(D));
  its candidate thresholds are all the bin edges of those features, and all the candidates of
  all nodes of a level are scored at once: a class histogram per (node, feature, bin), its
  cumulative sum over the bins gives c_l for every threshold, c_r = c_n - c_l, then the
  weighted child index above, and the arg-min per node (ties: first feature drawn, then lowest
  threshold). The training runs that search compiled (`forest_kernel.py`): each (node, feature)
  pair's samples are walked in code order, updating c_l, Pi c_l and the two quadratic forms
  sample by sample, O(classes) per sample and feature. The histograms of the numpy search
  (`method="dense"`: nodes x features x bins x classes; `"sparse"`: sorted runs of the bins that
  occur) remain for checking it: dense and compiled make the same choices (bit for bit under
  Gini); the sparse form's subtraction of running totals across segments loses about 1e-11 of a
  score, enough to pick a worse split among near-equal ones;
- a node becomes a leaf at `max_depth`, below `min_samples_split` samples, when C(n) = 0, or when
  no split leaves `min_samples_leaf` samples on each side.

Trees are flat arrays (feature, threshold, left, right, leaf -> leaf class counts), and
prediction walks all samples and all trees one level at a time. Trees grow in worker processes
(fork); tree t draws from its own `SeedSequence(seed).spawn`, so a seed gives the same forest for
any number of workers.
"""

from __future__ import annotations

import ctypes
import json
import multiprocessing
import os
import time
import zipfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import ConfigError, DatabaseError
from ..io.files import read_npz_manifest, save_npz_atomically

FORMAT_NAME = "fd_active_recog.classes.forest"
FORMAT_VERSION = 1
MAX_BINS = 256  # codes are uint8
MAX_DEPTH = 30
# Histogram cells (samples or bins x features x classes) one block of the split search holds.
_BLOCK_CELLS = 1 << 22
# Rows sampled to place the bin edges.
_BIN_ROWS = 1 << 16
_ARRAYS = ("feature", "threshold", "left", "right", "leaf", "leaf_counts", "roots", "Pi")


class ForestFileError(DatabaseError, ConfigError):
    """A forest file is missing, foreign, of another format version or corrupt (a DatabaseError and a ConfigError)."""


# --- the criterion (eq. 8) ---------------------------------------------------------------------------------------


def similarity_weights(D: np.ndarray, sigma: float) -> np.ndarray:
    """Pi_ij = 1 - exp(-D_ij^2 / sigma^2) of a class distance matrix D (paper 002, eq. 8)."""
    d = np.asarray(D, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1] or d.shape[0] < 1:
        raise ConfigError(f"the class distance matrix must be square, got shape {d.shape}")
    if not np.isfinite(d).all() or (d < 0).any():
        raise ConfigError("class distances must be finite and >= 0")
    if not np.isfinite(sigma) or sigma <= 0:
        raise ConfigError(f"sigma must be a positive number, got {sigma!r}")
    return check_weights(1.0 - np.exp(-((d / float(sigma)) ** 2)))


def gini_weights(n_classes: int) -> np.ndarray:
    """Pi = 1 - I: the diversity index (eq. 8) is then the Gini index."""
    if isinstance(n_classes, bool) or int(n_classes) != n_classes or n_classes < 1:
        raise ConfigError(f"the number of classes must be a whole number >= 1, got {n_classes!r}")
    return 1.0 - np.eye(int(n_classes))


def check_weights(Pi: np.ndarray, n_classes: int | None = None) -> np.ndarray:
    """Validate a weighting matrix Pi: square, finite, >= 0, symmetric; return it as float64."""
    P = np.array(Pi, dtype=np.float64)
    if P.ndim != 2 or P.shape[0] != P.shape[1] or P.shape[0] < 1:
        raise ConfigError(f"Pi must be a square matrix, got shape {P.shape}")
    if n_classes is not None and P.shape[0] != n_classes:
        raise ConfigError(f"Pi is {P.shape[0]}x{P.shape[0]} but there are {n_classes} classes")
    if not np.isfinite(P).all() or (P < 0).any():
        raise ConfigError("Pi must be finite and >= 0")
    if not np.allclose(P, P.T, rtol=0, atol=1e-12):
        raise ConfigError("Pi must be symmetric")
    return P


def diversity_index(p: np.ndarray, Pi: np.ndarray) -> np.ndarray:
    """C(n) = p_n^T Pi p_n of class distributions p (..., classes) (paper 002, eq. 8)."""
    q = np.asarray(p, dtype=np.float64)
    return ((q @ Pi) * q).sum(axis=-1)


def _quad(c: np.ndarray, Pi: np.ndarray) -> np.ndarray:
    """c^T Pi c over the last axis of class counts c."""
    a = c.astype(np.float64, copy=False)
    return np.einsum("...i,...i->...", a @ Pi, a)


def is_gini(Pi: np.ndarray) -> bool:
    """True when Pi = 1 - I (the index is Gini's, and the search skips the product with Pi)."""
    return bool(np.array_equal(Pi, 1.0 - np.eye(Pi.shape[0])))


def _child_index(
    left: np.ndarray,
    n_l: np.ndarray,
    cross: np.ndarray,
    n: np.ndarray,
    Q: np.ndarray,
    Pi: np.ndarray,
    gini: bool,
    min_leaf: int,
) -> np.ndarray:
    """n_l C(l) + n_r C(r) (eq. 8) of N candidate splits; inf where a side has < min_leaf samples.

    left: (C, N) class counts c_l of the left sides (class-major), n_l (N,) their sizes; per candidate,
    n and Q = c_n^T Pi c_n of its node and cross = (Pi c_n)^T c_l. The right side is never built:
    with c_r = c_n - c_l,  c_r^T Pi c_r = Q - 2 cross + c_l^T Pi c_l.
    """
    if gini:  # c^T (1 - I) c = n^2 - |c|^2
        q_l = n_l * n_l - np.einsum("ig,ig->g", left, left)
    else:
        q_l = np.einsum("ig,ig->g", Pi @ left, left)
    q_r = Q - 2 * cross + q_l
    n_r = n - n_l
    ok = (n_l >= min_leaf) & (n_r >= min_leaf)
    with np.errstate(divide="ignore", invalid="ignore"):
        score = q_l / n_l + q_r / n_r
    return np.where(ok, score, np.inf)


def _node_terms(counts: np.ndarray, Pi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per node: size n, W = Pi c_n (L, C) and Q = c_n^T Pi c_n, as float64."""
    c = counts.astype(np.float64)
    W = c @ Pi
    return c.sum(axis=1), W, np.einsum("li,li->l", W, c)


# --- parameters ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ForestParams:
    """Training settings (paper 002: 30 trees, depth 30)."""

    n_trees: int = 30
    max_depth: int = 30
    min_samples_leaf: int = 1
    min_samples_split: int = 2
    max_features: int | float | str = "sqrt"  # "sqrt", "log2", a count, or a fraction of the features
    n_bins: int = MAX_BINS
    bootstrap: bool = True  # with replacement; False: a sub-sample without replacement
    max_samples: int | float | None = None  # samples per tree: a count or a fraction (None: all)
    seed: int = 0

    def __post_init__(self) -> None:
        def whole(name: str, lo: int, hi: int | None = None) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo or (hi is not None and v > hi):
                span = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
                raise ConfigError(f"forest {name} must be a whole number {span}, got {v!r}")

        whole("n_trees", 1)
        whole("max_depth", 0, MAX_DEPTH)
        whole("min_samples_leaf", 1)
        whole("min_samples_split", 2)
        whole("n_bins", 2, MAX_BINS)
        whole("seed", 0)
        mf = self.max_features
        if isinstance(mf, str):
            if mf not in ("sqrt", "log2"):
                raise ConfigError(f"forest max_features must be 'sqrt', 'log2', a count or a fraction, got {mf!r}")
        elif (
            isinstance(mf, bool)
            or not isinstance(mf, int | float | np.integer | np.floating)
            or not (
                (isinstance(mf, int | np.integer) and mf >= 1) or (isinstance(mf, float | np.floating) and 0 < mf <= 1)
            )
        ):
            raise ConfigError(f"forest max_features must be a count >= 1 or a fraction in (0, 1], got {mf!r}")
        ms = self.max_samples
        if ms is not None and (
            isinstance(ms, bool)
            or not (
                (isinstance(ms, int | np.integer) and ms >= 1) or (isinstance(ms, float | np.floating) and 0 < ms <= 1)
            )
        ):
            raise ConfigError(f"forest max_samples must be None, a count >= 1 or a fraction in (0, 1], got {ms!r}")
        if not isinstance(self.bootstrap, bool | np.bool_):
            raise ConfigError(f"forest bootstrap must be true or false, got {self.bootstrap!r}")

    def features_per_node(self, n_features: int) -> int:
        """How many features a node draws (at least 1, at most all)."""
        mf = self.max_features
        if mf == "sqrt":
            k = int(np.sqrt(n_features))
        elif mf == "log2":
            k = int(np.log2(n_features)) if n_features > 1 else 1
        elif isinstance(mf, float | np.floating):
            k = int(round(mf * n_features))
        else:
            k = int(mf)
        return int(min(max(k, 1), n_features))

    def samples_per_tree(self, n_samples: int) -> int:
        """How many samples each tree is grown on."""
        ms = self.max_samples
        if ms is None:
            k = n_samples
        elif isinstance(ms, float | np.floating):
            k = int(round(ms * n_samples))
        else:
            k = int(ms)
        k = max(k, 1)
        return k if self.bootstrap else min(k, n_samples)


# --- binning -------------------------------------------------------------------------------------------------


def fit_bins(X: np.ndarray, n_bins: int = MAX_BINS, max_rows: int = _BIN_ROWS, seed: int = 0) -> np.ndarray:
    """(D, n_bins-1) bin edges per feature, ascending, padded with +inf: quantile midpoints of up to `max_rows`
    rows, or the midpoints between all distinct values where a feature has at most `n_bins` of them."""
    X = np.asarray(X)
    n, D = X.shape
    if not 2 <= n_bins <= MAX_BINS:
        raise ConfigError(f"n_bins must be in [2, {MAX_BINS}], got {n_bins}")
    rows = np.sort(np.random.default_rng(seed).choice(n, max_rows, replace=False)) if n > max_rows else None
    edges = np.full((D, n_bins - 1), np.inf)
    chunk = max(1, _BLOCK_CELLS // max(1, min(n, max_rows)))
    for s in range(0, D, chunk):
        sub = X[:, s : s + chunk] if rows is None else X[rows, s : s + chunk]
        srt = np.sort(np.asarray(sub, dtype=np.float64), axis=0)  # (m, d)
        m = srt.shape[0]
        distinct = 1 + (np.diff(srt, axis=0) > 0).sum(axis=0)
        # quantile cuts: between order statistics pos-1 and pos
        pos = np.unique(np.clip((np.arange(1, n_bins) * m) // n_bins, 1, m - 1)) if m > 1 else np.zeros(0, int)
        for j in range(srt.shape[1]):
            col = srt[:, j]
            if distinct[j] <= n_bins:
                u = np.unique(col)
                e = (u[:-1] + u[1:]) / 2
            else:
                e = np.unique((col[pos - 1] + col[pos]) / 2)
            edges[s + j, : len(e)] = e
    return edges


def bin_features(X: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(n, D) uint8 codes: code = number of edges <= x, so code <= b  <=>  x < edges[d, b] (compiled)."""
    from .forest_kernel import bin_codes

    X = np.asarray(X)
    n, D = X.shape
    if edges.shape[0] != D:
        raise ValueError(f"{edges.shape[0]} features of bin edges for {D} features")
    # The finite edges of each feature come first (fit_bins pads with +inf).
    n_edges = np.isfinite(edges).sum(axis=1).astype(np.int64)
    return bin_codes(X, np.ascontiguousarray(edges, dtype=np.float64), n_edges)


@dataclass(frozen=True)
class BinnedFeatures:
    """Features cut into bins once (`fit_bins`, `bin_features`), for forests grown on the same rows:
    method C's three forests share one set (F_A and F_C on its first rows)."""

    codes: np.ndarray  # (n, D) uint8
    edges: np.ndarray  # (D, n_bins - 1) ascending, padded with +inf

    @classmethod
    def of(cls, X: np.ndarray, n_bins: int = MAX_BINS, seed: int = 0) -> BinnedFeatures:
        """Checked (finite, non-empty 2-D) features X (n, D), binned."""
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
            raise ValueError(f"X must be a non-empty (n, D) array, got shape {X.shape}")
        step = max(1, _BLOCK_CELLS // X.shape[1])
        if not all(np.isfinite(X[i : i + step]).all() for i in range(0, X.shape[0], step)):
            raise ValueError("X holds NaN or infinite values")
        edges = fit_bins(X, n_bins, seed=seed)
        return cls(bin_features(X, edges), edges)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, features)."""
        return self.codes.shape

    def head(self, rows: int) -> BinnedFeatures:
        """The first `rows` rows (a view of the codes, the same edges)."""
        return BinnedFeatures(self.codes[:rows], self.edges)


def split_scores(
    codes: np.ndarray, y: np.ndarray, Pi: np.ndarray, n_bins: int, min_samples_leaf: int = 1
) -> np.ndarray:
    """(f, n_bins-1) weighted child index n_l C(l) + n_r C(r) (eq. 8) of every split "code <= b goes left" of
    one node holding samples `codes` (m, f) with labels y; inf where a side gets < min_samples_leaf samples."""
    codes, y, Pi = _node_inputs(codes, y, Pi, n_bins)
    m, f = codes.shape
    counts = np.bincount(y, minlength=Pi.shape[0])[None]
    return _dense_scores(
        codes, np.zeros(m, np.int64), y, counts, Pi, is_gini(Pi), n_bins, min_samples_leaf
    )[0]


def best_split(
    codes: np.ndarray, y: np.ndarray, Pi: np.ndarray, n_bins: int, min_samples_leaf: int = 1, method: str = "auto"
) -> tuple[int, int, float]:
    """(feature column, bin b, weighted child index) of one node's best split "code <= b goes left", through
    the training's search (`method`: "auto" or "compiled", the compiled walk; "dense" or "sparse"
    histograms); column -1 if none is valid."""
    if method not in ("auto", "compiled", "dense", "sparse", "histogram"):
        raise ValueError(f"method must be auto, compiled, dense, sparse or histogram, got {method!r}")
    codes, y, Pi = _node_inputs(codes, y, Pi, n_bins)
    m, f = codes.shape
    counts = np.bincount(y, minlength=Pi.shape[0])[None]
    score, slot, b = _best_splits(
        codes, np.arange(m), np.zeros(m, np.int64), y, np.arange(f)[None], counts, Pi, n_bins, min_samples_leaf, method
    )
    if not np.isfinite(score[0]):
        return -1, -1, float("inf")
    return int(slot[0]), int(b[0]), float(score[0])


def _node_inputs(codes: np.ndarray, y: np.ndarray, Pi: np.ndarray, n_bins: int) -> tuple:
    """Checked (codes, labels, Pi) of one node for split_scores / best_split."""
    codes = np.asarray(codes)
    y = np.asarray(y)
    Pi = check_weights(Pi)
    if codes.ndim != 2 or codes.shape[0] < 1 or y.shape != (codes.shape[0],):
        raise ValueError(f"codes must be (m, f) with m >= 1 and y (m,), got {codes.shape} and {y.shape}")
    if codes.min() < 0 or codes.max() >= n_bins:
        raise ValueError(f"codes must be in [0, {n_bins - 1}]")
    if y.min() < 0 or y.max() >= Pi.shape[0]:
        raise ValueError(f"labels must be in [0, {Pi.shape[0] - 1}]")
    return codes.astype(np.int64), y.astype(np.int64), Pi


def _dense_scores(g, node, y, counts, Pi, gini, B, min_leaf):
    """(L, f, B-1) weighted child index of every (node, slot, bin) from dense cumulative class histograms."""
    L, C = counts.shape
    f = g.shape[1]
    key = ((y[:, None] * L + node[:, None]) * f + np.arange(f)) * B + g  # class-major cells (C, L, f, B)
    H = np.bincount(key.ravel(), minlength=C * L * f * B).reshape(C, L, f, B)
    left = np.cumsum(H, axis=3, dtype=np.float64)[..., :-1]  # class counts of "code <= b"
    n, W, Q = _node_terms(counts, Pi)
    cross = np.einsum("clfb,lc->lfb", left, W)
    shape = (L, f, B - 1)
    score = _child_index(
        left.reshape(C, -1),
        left.sum(axis=0).ravel(),
        cross.ravel(),
        np.broadcast_to(n[:, None, None], shape).ravel(),
        np.broadcast_to(Q[:, None, None], shape).ravel(),
        Pi,
        gini,
        min_leaf,
    )
    return score.reshape(shape)


def _block_dense(g, node, y, counts, Pi, gini, B, min_leaf):
    """Best (score, slot, bin) per node of one block, from dense cumulative histograms."""
    L = counts.shape[0]
    f = g.shape[1]
    score = _dense_scores(g, node, y, counts, Pi, gini, B, min_leaf).reshape(L, f * (B - 1))
    k = np.argmin(score, axis=1)
    return score[np.arange(L), k], k // (B - 1), k % (B - 1)


def _block_sparse(g, node, y, counts, Pi, gini, B, min_leaf):
    """Best (score, slot, bin) per node of one block, from the sorted runs of (node, slot, bin, class) keys.

    Every (node, slot) segment holds all its node's samples, so subtracting the previous segment's
    totals at each segment start turns one cumulative sum over all cells into per-segment sums.
    """
    L, C = counts.shape
    f = g.shape[1]
    n, W, Q = _node_terms(counts, Pi)
    key = (((node[:, None] * f + np.arange(f)) * B + g) * C + y[:, None]).ravel()
    key.sort()
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    n_run = np.diff(np.r_[starts, key.size]).astype(np.float64)
    run = key[starts]
    group = run // C  # (node, slot, bin) cells that occur
    cls = run - group * C
    new_group = np.r_[True, group[1:] != group[:-1]]
    gid = np.cumsum(new_group) - 1
    G = int(gid[-1]) + 1
    nd_run = group // (B * f)
    n_g = np.bincount(gid, weights=n_run, minlength=G)
    cross_g = np.bincount(gid, weights=W[nd_run, cls] * n_run, minlength=G)
    group = group[new_group]
    seg = group // B  # node * f + slot
    b = group - seg * B
    nd = seg // f
    first = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
    prev = nd[first[:-1]]  # node of the segment before each segment start
    left = np.zeros((C, G))
    left[cls, gid] = n_run
    left[:, first[1:]] -= counts.T[:, prev]
    n_g[first[1:]] -= n[prev]
    cross_g[first[1:]] -= Q[prev]
    np.cumsum(left, axis=1, out=left)  # class counts of "code <= b" within each (node, slot)
    score = _child_index(left, np.cumsum(n_g), np.cumsum(cross_g), n[nd], Q[nd], Pi, gini, min_leaf)
    node_first = np.flatnonzero(np.r_[True, nd[1:] != nd[:-1]])
    node_row = np.repeat(np.arange(len(node_first)), np.diff(np.r_[node_first, G]))
    lowest = np.minimum.reduceat(score, node_first)
    hits = np.flatnonzero(score == lowest[node_row])
    pick = hits[np.r_[True, node_row[hits[1:]] != node_row[hits[:-1]]]]  # first minimum of each node
    out_score = np.full(L, np.inf)
    out_slot = np.zeros(L, np.int64)
    out_bin = np.zeros(L, np.int64)
    out_score[nd[pick]] = score[pick]
    out_slot[nd[pick]] = seg[pick] - nd[pick] * f
    out_bin[nd[pick]] = b[pick]
    return out_score, out_slot, out_bin


def _best_splits(codes, rows, node, y, F, counts, Pi, B, min_leaf, method="auto"):
    """Best split per node of a level: samples `rows` (sorted by `node`, ids 0..L-1), node features F (L, f).

    "auto" and "compiled": the compiled walk (`forest_kernel.level_best_splits`). "dense", "sparse" and
    "histogram" (dense for blocks of large nodes, sparse for the rest: the search before the compiled
    one): the histogram search, through blocks of consecutive nodes (and of feature slots for a node
    too large for one block); a later block replaces an earlier choice only when strictly better,
    keeping the (slot, bin) tie order.
    """
    if method in ("auto", "compiled"):
        from .forest_kernel import level_best_splits

        node_start = np.r_[0, np.cumsum(counts.sum(axis=1))].astype(np.int64)
        return level_best_splits(codes, np.asarray(rows, np.int64), node_start, np.asarray(F, np.int64),
                                 np.asarray(y, np.int64), np.asarray(counts, np.int64),
                                 np.asarray(Pi, np.float64), is_gini(Pi), int(B), int(min_leaf))
    L, f = F.shape
    C = counts.shape[1]
    gini = is_gini(Pi)
    best = np.full(L, np.inf)
    best_slot = np.zeros(L, np.int64)
    best_bin = np.zeros(L, np.int64)
    size = counts.sum(axis=1)
    node_start = np.r_[0, np.cumsum(size)]
    cells = size * f * C
    block = (np.cumsum(cells) - cells) // _BLOCK_CELLS
    cut = np.r_[0, np.flatnonzero(np.diff(block)) + 1, L]
    for a, z in zip(cut[:-1], cut[1:], strict=True):
        s0, s1 = node_start[a], node_start[z]
        m = s1 - s0
        nb = node[s0:s1] - a
        yb = y[s0:s1]
        rb = rows[s0:s1]
        dense = method == "dense" or (method == "histogram" and (z - a) * B <= m)
        step = max(1, _BLOCK_CELLS // max(1, m * C))
        for j0 in range(0, f, step):
            slots = F[a:z, j0 : j0 + step]
            g = codes[rb[:, None], slots[nb]].astype(np.int64)
            run = _block_dense if dense else _block_sparse
            sc, sl, bn = run(g, nb, yb, counts[a:z], Pi, gini, B, min_leaf)
            better = sc < best[a:z]
            best[a:z] = np.where(better, sc, best[a:z])
            best_slot[a:z] = np.where(better, sl + j0, best_slot[a:z])
            best_bin[a:z] = np.where(better, bn, best_bin[a:z])
    return best, best_slot, best_bin


def _sample_features(rng: np.random.Generator, L: int, D: int, f: int) -> np.ndarray:
    """(L, f) features per node, each row a uniform f-subset of range(D) (Floyd's algorithm, all nodes at once)."""
    out = np.empty((L, f), dtype=np.int64)
    for k in range(f):
        j = D - f + k
        t = rng.integers(0, j + 1, size=L)
        if k:
            t = np.where((out[:, :k] == t[:, None]).any(axis=1), j, t)
        out[:, k] = t
    return out


# --- growing one tree ----------------------------------------------------------------------------------------


def _grow_tree(
    codes: np.ndarray,
    y: np.ndarray,
    edges: np.ndarray,
    Pi: np.ndarray,
    params: ForestParams,
    seed: np.random.SeedSequence,
) -> dict[str, np.ndarray]:
    """One tree as flat arrays (node ids breadth-first, root 0), grown level by level."""
    rng = np.random.default_rng(seed)
    n, D = codes.shape
    C = Pi.shape[0]
    B = params.n_bins
    f = params.features_per_node(D)
    m = params.samples_per_tree(n)
    rows = np.sort(rng.integers(0, n, size=m) if params.bootstrap else rng.choice(n, size=m, replace=False))
    node = np.zeros(m, dtype=np.int64)
    ys = y[rows]
    L = 1
    min_split = max(params.min_samples_split, 2 * params.min_samples_leaf)
    next_id = 1
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("feature", "threshold", "left", "right", "leaf")}
    leaf_counts: list[np.ndarray] = []
    n_leaves = 0
    for depth in range(params.max_depth + 1):
        counts = np.bincount(node * C + ys, minlength=L * C).reshape(L, C)
        size = counts.sum(axis=1)
        nC = _quad(counts, Pi) / size  # n C(n)
        feat = np.full(L, -1, dtype=np.int64)
        cut = np.zeros(L, dtype=np.int64)
        can = (depth < params.max_depth) & (size >= min_split) & (nC > 1e-12 * size)
        if can.any():
            cand = np.flatnonzero(can)
            F = _sample_features(rng, len(cand), D, f)
            sel = can[node]
            local = np.cumsum(can) - 1
            score, slot, b = _best_splits(
                codes, rows[sel], local[node[sel]], ys[sel], F, counts[cand], Pi, B, params.min_samples_leaf
            )
            ok = np.isfinite(score)
            feat[cand[ok]] = F[ok, slot[ok]]
            cut[cand[ok]] = b[ok]
        split = feat >= 0
        k = np.cumsum(split) - 1
        n_split = int(split.sum())
        left = np.where(split, next_id + 2 * k, -1)
        right = np.where(split, left + 1, -1)
        next_id += 2 * n_split
        leaf = np.full(L, -1, dtype=np.int64)
        leaf[~split] = n_leaves + np.arange(L - n_split)
        n_leaves += L - n_split
        leaf_counts.append(counts[~split])
        parts["feature"].append(feat)
        parts["threshold"].append(np.where(split, edges[np.maximum(feat, 0), cut], np.nan))
        parts["left"].append(left)
        parts["right"].append(right)
        parts["leaf"].append(leaf)
        if not n_split:
            break
        keep = split[node]
        rows, node, ys = rows[keep], node[keep], ys[keep]
        go_right = codes[rows, feat[node]] > cut[node]
        node = 2 * k[node] + go_right
        order = np.argsort(node, kind="stable")
        rows, node, ys = rows[order], node[order], ys[order]
        L = 2 * n_split
    tree = {k: np.concatenate(v) for k, v in parts.items()}
    tree["leaf_counts"] = np.concatenate(leaf_counts).astype(np.int32)
    tree["depth"] = np.array(depth)
    return tree


_SHARED: dict = {}


def _single_threaded_blas() -> None:
    """Best effort: one OpenBLAS thread in this process (the workers already use every core; without it each
    worker's product with Pi would start a thread per core and the workers would fight over the cores)."""
    try:
        with open("/proc/self/maps") as fh:
            paths = (line.split()[-1] for line in fh if len(line.split()) >= 6)
            libs = {p for p in paths if "openblas" in p.lower() and ".so" in p}
    except OSError:
        return
    for path in sorted(libs):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads64_", "openblas_set_num_threads64_", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(1))
                break


def _init_worker(codes, y, edges, Pi, params) -> None:
    """Worker initialiser: the training data, inherited through fork (no copy); one BLAS thread."""
    _SHARED.update(codes=codes, y=y, edges=edges, Pi=Pi, params=params)
    _single_threaded_blas()


def _grow_shared(t: int, seed: np.random.SeedSequence) -> tuple[int, dict[str, np.ndarray]]:
    """Grow tree t in a worker."""
    s = _SHARED
    return t, _grow_tree(s["codes"], s["y"], s["edges"], s["Pi"], s["params"], seed)


# --- the forest ----------------------------------------------------------------------------------------------


@dataclass
class RandomForest:
    """A trained forest: all trees' nodes in flat arrays; p(class | x) = mean of the reached leaves' distributions."""

    feature: np.ndarray  # (N,) int32, -1 at a leaf
    threshold: np.ndarray  # (N,) float64: x[feature] < threshold goes left
    left: np.ndarray  # (N,) int32 global node ids, -1 at a leaf
    right: np.ndarray  # (N,) int32
    leaf: np.ndarray  # (N,) int32 row of leaf_counts, -1 at an inner node
    leaf_counts: np.ndarray  # (leaves, classes) int32: class histogram of the leaf's training samples
    roots: np.ndarray  # (T,) int64 node id of every tree's root
    Pi: np.ndarray  # (classes, classes) the criterion's weights
    n_features: int
    params: ForestParams
    info: dict  # training facts (seconds, depth, nodes)

    @property
    def n_classes(self) -> int:
        """Number of classes (labels 0..n_classes-1)."""
        return int(self.Pi.shape[0])

    @property
    def n_trees(self) -> int:
        """Number of trees."""
        return int(len(self.roots))

    @cached_property
    def leaf_distributions(self) -> np.ndarray:
        """(leaves, classes) p of every leaf: its class counts over their sum."""
        counts = self.leaf_counts.astype(np.float64)
        return counts / np.maximum(counts.sum(axis=1, keepdims=True), 1.0)

    @property
    def depth(self) -> int:
        """Depth of the deepest tree."""
        return int(self.info.get("depth", self.params.max_depth))

    @classmethod
    def fit(
        cls,
        X: np.ndarray | BinnedFeatures,
        y: np.ndarray,
        params: ForestParams = ForestParams(),
        Pi: np.ndarray | None = None,
        class_distances: np.ndarray | None = None,
        sigma: float | None = None,
        n_classes: int | None = None,
        workers: int | None = None,
        progress: bool | Callable[[int, int], None] = False,
    ) -> RandomForest:
        """Grow a forest on features X (n, D), or features binned once (`BinnedFeatures`), and labels y
        in 0..C-1, split by the index of eq. (8).

        The criterion's weights are `Pi`, or `similarity_weights(class_distances, sigma)`, or (neither
        given) Gini's 1 - I over `n_classes` (default max(y) + 1). `workers` processes (default: all
        cores, at most one per tree) grow the trees; `progress` is True for a tqdm bar or a callable
        called with (trees done, trees) after each tree.
        """
        started = time.perf_counter()
        binned_in = isinstance(X, BinnedFeatures)
        if not binned_in:
            X = np.asarray(X)
            if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
                raise ValueError(f"X must be a non-empty (n, D) array, got shape {X.shape}")
        y = np.asarray(y)
        if y.shape != (X.shape[0],) or not (np.issubdtype(y.dtype, np.integer) or y.dtype == bool):
            raise ValueError(f"y must be ({X.shape[0]},) integer labels, got {y.dtype} {y.shape}")
        if binned_in and X.edges.shape[1] != params.n_bins - 1:
            raise ValueError(f"features binned into {X.edges.shape[1] + 1} bins for a forest of {params.n_bins}")
        if Pi is not None and class_distances is not None:
            raise ConfigError("give Pi or class distances (and sigma), not both")
        if class_distances is not None:
            if sigma is None:
                raise ConfigError("class distances need sigma")
            Pi = similarity_weights(class_distances, sigma)
        if Pi is None:
            Pi = gini_weights(n_classes if n_classes is not None else int(y.max()) + 1)
        Pi = check_weights(Pi, n_classes)
        C = Pi.shape[0]
        if y.min() < 0 or y.max() >= C:
            raise ValueError(f"labels must be in [0, {C - 1}], got [{y.min()}, {y.max()}]")
        y = y.astype(np.int64)
        features = X if binned_in else BinnedFeatures.of(X, params.n_bins, params.seed)
        codes, edges = features.codes, features.edges
        binned = time.perf_counter()
        T = params.n_trees
        seeds = np.random.SeedSequence(params.seed).spawn(T)
        workers = min(T, os.cpu_count() or 1) if workers is None else int(workers)
        if workers < 1:
            raise ConfigError(f"workers must be >= 1, got {workers}")
        bar = None
        if progress is True:
            from tqdm import tqdm

            bar = tqdm(total=T, desc="growing trees", unit="tree")
        trees: list[dict[str, np.ndarray] | None] = [None] * T

        def done(t: int, tree: dict[str, np.ndarray]) -> None:
            trees[t] = tree
            finished = sum(tr is not None for tr in trees)
            if bar is not None:
                bar.update(1)
            elif callable(progress):
                progress(finished, T)

        try:
            if workers == 1:
                for t in range(T):
                    done(t, _grow_tree(codes, y, edges, Pi, params, seeds[t]))
            else:
                ctx = multiprocessing.get_context("fork")
                pool = ProcessPoolExecutor(
                    workers, mp_context=ctx, initializer=_init_worker, initargs=(codes, y, edges, Pi, params)
                )
                try:
                    futures = [pool.submit(_grow_shared, t, seeds[t]) for t in range(T)]
                    for fut in as_completed(futures):
                        done(*fut.result())
                except BaseException:
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
                pool.shutdown()
        finally:
            if bar is not None:
                bar.close()
        forest = cls._assemble(trees, Pi, X.shape[1], params)
        forest.info.update(
            bin_seconds=binned - started,
            train_seconds=time.perf_counter() - started,
            n_samples=int(X.shape[0]),
            workers=workers,
        )
        return forest

    @classmethod
    def _assemble(cls, trees: list, Pi: np.ndarray, n_features: int, params: ForestParams) -> RandomForest:
        """Concatenate per-tree arrays into one flat forest."""
        sizes = np.array([len(t["feature"]) for t in trees])
        offsets = np.r_[0, np.cumsum(sizes)[:-1]]
        n_leaf = np.array([len(t["leaf_counts"]) for t in trees])
        leaf_off = np.r_[0, np.cumsum(n_leaf)[:-1]]

        def shift(a: np.ndarray, by: int) -> np.ndarray:
            return np.where(a >= 0, a + by, -1)

        depth = max(int(t["depth"]) for t in trees)
        forest = cls(
            feature=np.concatenate([t["feature"] for t in trees]).astype(np.int32),
            threshold=np.concatenate([t["threshold"] for t in trees]).astype(np.float64),
            left=np.concatenate([shift(t["left"], o) for t, o in zip(trees, offsets, strict=True)]).astype(np.int32),
            right=np.concatenate([shift(t["right"], o) for t, o in zip(trees, offsets, strict=True)]).astype(np.int32),
            leaf=np.concatenate([shift(t["leaf"], o) for t, o in zip(trees, leaf_off, strict=True)]).astype(np.int32),
            leaf_counts=np.concatenate([t["leaf_counts"] for t in trees]).astype(np.int32),
            roots=offsets.astype(np.int64),
            Pi=np.asarray(Pi, dtype=np.float64),
            n_features=int(n_features),
            params=params,
            info={"depth": depth, "nodes": int(sizes.sum()), "leaves": int(n_leaf.sum())},
        )
        return forest

    def predict_proba(self, X: np.ndarray, chunk_rows: int | None = None) -> np.ndarray:
        """(n, classes) mean over the trees of the reached leaves' class distributions."""
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ValueError(f"X must be (n, {self.n_features}), got shape {X.shape}")
        n, T, C = X.shape[0], self.n_trees, self.n_classes
        dist = self.leaf_distributions
        out = np.empty((n, C))
        step = chunk_rows or max(1, _BLOCK_CELLS // (T * max(C, 8)))
        for s in range(0, n, step):
            Xc = X[s : s + step]
            r = Xc.shape[0]
            node = np.broadcast_to(self.roots, (r, T)).ravel().copy()  # (row, tree) flattened
            row = np.repeat(np.arange(r), T)
            active = np.flatnonzero(self.feature[node] >= 0)
            while active.size:  # one level of every tree per pass
                nd = node[active]
                go_left = Xc[row[active], self.feature[nd]] < self.threshold[nd]
                nd = np.where(go_left, self.left[nd], self.right[nd])
                node[active] = nd
                active = active[self.feature[nd] >= 0]
            out[s : s + r] = dist[self.leaf[node]].reshape(r, T, C).mean(axis=1)
        return out

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(n,) the most probable class of each row."""
        return np.argmax(self.predict_proba(X), axis=1)

    # --- files ---

    def save(self, path: str | Path) -> None:
        """Write the forest to an .npz (format name and version in a JSON manifest), atomically."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        manifest = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "created_by": f"fd_active_recog {__version__}",
            "n_features": self.n_features,
            "n_classes": self.n_classes,
            "params": asdict(self.params),
            "info": self.info,
        }
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        arrays["manifest"] = np.frombuffer(json.dumps(manifest).encode(), dtype=np.uint8)
        save_npz_atomically(target, arrays)

    @classmethod
    def load(cls, path: str | Path) -> RandomForest:
        """Read a forest file; a missing, foreign, other-version or corrupt file raises ForestFileError."""
        return load_forest(path)


def load_forest(path: str | Path) -> RandomForest:
    """Read and check a forest .npz written by RandomForest.save; any problem is a ForestFileError naming it."""
    p = Path(path)
    if not p.is_file():
        raise ForestFileError(f"forest file not found: {p}")
    try:
        with np.load(p, allow_pickle=False) as npz:
            manifest = read_npz_manifest(npz, p, ForestFileError, "forest", FORMAT_NAME, FORMAT_VERSION,
                                         "train the forest again")
            missing = [a for a in _ARRAYS if a not in npz.files]
            if missing:
                raise ForestFileError(f"{p} is incomplete: missing {missing}")
            arrays = {a: npz[a] for a in _ARRAYS}
        params = ForestParams(**manifest["params"])
        forest = RandomForest(
            n_features=int(manifest["n_features"]), params=params, info=dict(manifest["info"]), **arrays
        )
    except ForestFileError:
        raise
    except (
        OSError,
        ValueError,
        KeyError,
        TypeError,
        EOFError,
        zipfile.BadZipFile,
        UnicodeDecodeError,
        ConfigError,
    ) as exc:
        raise ForestFileError(f"{p} is corrupt or not a forest: {exc}") from None
    _check_forest(p, forest)
    return forest


def _check_forest(p: Path, f: RandomForest) -> None:
    """Shapes and node references of a loaded forest."""
    N = len(f.feature)
    ok = (
        all(len(a) == N for a in (f.threshold, f.left, f.right, f.leaf))
        and f.Pi.ndim == 2
        and f.Pi.shape[0] == f.Pi.shape[1]
        and f.leaf_counts.ndim == 2
        and f.leaf_counts.shape[1] == f.Pi.shape[0]
        and f.roots.ndim == 1
        and len(f.roots) >= 1
        and ((f.roots >= 0) & (f.roots < N)).all()
        and (f.feature < f.n_features).all()
    )
    inner = f.feature >= 0
    ok = ok and bool(((f.left[inner] > 0) & (f.left[inner] < N) & (f.right[inner] > 0) & (f.right[inner] < N)).all())
    ok = ok and bool(((f.leaf[~inner] >= 0) & (f.leaf[~inner] < len(f.leaf_counts))).all())
    if not ok:
        raise ForestFileError(f"{p} is corrupt: inconsistent node arrays")
