"""The compiled kernels of the depth cue against the library calls they replace: the voxel
grid against np.unique's, k-nearest distances and bounded nearest samples against cKDTree's,
normals against LAPACK's eigh, smooth regions against scipy's connected components, the ICP
system against its rows built in numpy, VFH's counts against the numpy binning."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fd_active_recog.depth.cloud import (
    Neighbourhoods,
    OrientedCloud,
    estimate_normals,
    remove_outliers,
    voxel_downsample,
)
from fd_active_recog.depth.descriptors import describe
from fd_active_recog.depth.icp import SurfaceSamples
from fd_active_recog.depth.neighbour_kernel import (
    knn_mean_distances,
    point_to_plane_system,
    radius_neighbours,
    smallest_eigenpairs,
    smooth_components,
    voxel_centroids,
)
from fd_active_recog.depth.pfh import angle_bin, pair_features
from fd_active_recog.depth.vfh import vfh_histogram
from fd_active_recog.depth.views import DepthSettings

seeds = st.integers(0, 2**32 - 1)


def _points(seed: int, n: int, coarse: bool) -> np.ndarray:
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(n, 3)) * rng.uniform(0.01, 1.0, 3)
    return np.round(points, 1) if coarse else points  # coincident points and exact ties


@given(seeds, st.integers(1, 3000), st.floats(0.005, 0.5), st.booleans())
@settings(max_examples=40, deadline=None)
def test_voxel_centroids_are_np_uniques_to_the_bit(seed, n, leaf, coarse):
    points = _points(seed, n, coarse)
    cells = np.floor(points / leaf).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    key = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    expected = np.stack([np.bincount(inverse, points[:, k]) for k in range(3)], axis=1) / counts[:, None]
    got, done = voxel_centroids(points, leaf, 1 << 22)
    assert done == (np.prod(span) <= 1 << 22)  # past that, the numpy path
    assert not done or np.array_equal(got, expected)
    assert not voxel_centroids(points, leaf, 0)[1] and np.array_equal(voxel_downsample(points, leaf), expected)


@given(seeds, st.integers(2, 600), st.integers(1, 20), st.floats(0.01, 2.0), st.booleans())
@settings(max_examples=60, deadline=None)
def test_knn_mean_distances_are_the_kd_trees_for_any_cell(seed, n, k, cell, coarse):
    points = _points(seed, n, coarse)
    assume(np.prod(np.floor(np.ptp(points, axis=0) / cell) + 1) <= 2e6)  # the test's memory
    k = min(k, n - 1)
    dist, _ = cKDTree(points).query(points, k + 1)
    assert np.allclose(knn_mean_distances(points, k, cell), dist[:, 1:].mean(axis=1), rtol=1e-12, atol=1e-15)


def test_outlier_removal_keeps_what_the_kd_tree_keeps():
    points = _points(3, 900, False)
    points[:5] += 20.0
    dist, _ = cKDTree(points).query(points, 17)
    mean = dist[:, 1:].mean(axis=1)
    assert np.array_equal(remove_outliers(points, 16, 2.5), points[mean <= mean.mean() + 2.5 * mean.std()])


@given(seeds, st.integers(1, 200), st.booleans())
@settings(max_examples=40, deadline=None)
def test_smallest_eigenpairs_are_eighs(seed, n, flat):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 3, 3)) * rng.uniform(1e-4, 10.0, (n, 1, 1))
    if flat:
        X[:, :, 2] = 0.0  # rank two: a plane's covariance
    cov = X @ np.transpose(X, (0, 2, 1))
    vec, small, trace = smallest_eigenpairs(cov)
    evals, evecs = np.linalg.eigh(cov)
    scale = evals[:, 2]
    assert np.allclose(small, evals[:, 0], atol=1e-12 * scale.max())
    assert np.allclose(trace, evals.sum(axis=1), rtol=1e-12)
    assert np.allclose(np.linalg.norm(vec, axis=1), 1.0)
    # The eigenvector where the smallest eigenvalue is well separated from the next.
    gap = (evals[:, 1] - evals[:, 0]) > 1e-6 * scale
    assert np.allclose(np.abs(np.einsum("ij,ij->i", vec, evecs[:, :, 0]))[gap], 1.0, atol=1e-9)


def test_normals_of_a_noisy_plane_match_eighs():
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-0.1, 0.1, (500, 2)), 0.5 + rng.normal(0, 1e-3, 500)])
    normals, curvature = estimate_normals(points, 0.02)
    start, index, _ = radius_neighbours(points, 0.02)
    for i in range(0, 500, 25):
        q = points[index[start[i]:start[i + 1]]]
        w, v = np.linalg.eigh(np.cov(q.T, bias=True))
        assert abs(abs(v[:, 0] @ normals[i]) - 1.0) < 1e-9 and normals[i, 2] < 0
        assert np.isclose(curvature[i], w[0] / w.sum(), rtol=1e-9, atol=1e-15)


@given(seeds, st.integers(2, 400), st.floats(0.05, 1.5))
@settings(max_examples=40, deadline=None)
def test_smooth_components_are_scipys_connected_components(seed, n, eps):
    rng = np.random.default_rng(seed)
    points = rng.uniform(0, 1, (n, 3))
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals[: n // 4] = normals[0]  # exact repeats: dot products of 1 to rounding, or past it: joined
    start, index, _ = radius_neighbours(points, 0.3)
    owner = np.repeat(np.arange(n), np.diff(start))
    close = np.arccos(np.clip(np.einsum("ij,ij->i", normals[owner], normals[index]), -1, 1)) < eps
    edge = close & (owner != index)
    graph = sparse.csr_matrix((np.ones(int(edge.sum())), (owner[edge], index[edge])), shape=(n, n))
    _, expected = connected_components(graph, directed=False)
    got = smooth_components(normals, start, index, eps)
    # The same partition, numbered in the order of each part's first point.
    first = {}
    relabel = np.array([first.setdefault(x, len(first)) for x in expected])
    assert np.array_equal(got, relabel)


@given(seeds, st.floats(0.0005, 0.05), st.floats(0.2, 3.0))
@settings(max_examples=30, deadline=None)
def test_nearest_samples_are_the_kd_trees(seed, bound, spread):
    rng = np.random.default_rng(seed)
    samples = SurfaceSamples.from_points(rng.uniform(-0.05, 0.05, (800, 3)), np.tile([0.0, 0.0, 1.0], (800, 1)),
                                         area=rng.uniform(1e-4, 1e-1))
    queries = rng.uniform(-0.05, 0.05, (300, 3)) * spread
    d, j = samples.nearest(queries, bound)
    d_ref, j_ref = cKDTree(samples.points).query(queries, distance_upper_bound=bound)
    assert np.array_equal(np.isfinite(d), np.isfinite(d_ref))
    hit = np.isfinite(d)
    assert np.allclose(d[hit], d_ref[hit], rtol=1e-12) and np.array_equal(j[~hit], j_ref[~hit])


def test_point_to_plane_system_is_its_rows_in_numpy():
    rng = np.random.default_rng(4)
    n = rng.normal(size=(2000, 3))
    samples = SurfaceSamples.from_points(rng.uniform(-0.05, 0.05, (2000, 3)), n / np.linalg.norm(n, axis=1)[:, None],
                                         area=0.01)
    q = rng.uniform(-0.06, 0.06, (500, 3))
    AtA, Atb, pairs, ss = point_to_plane_system(samples.points, samples.normals, *samples.grid, samples.cell, q, 0.004)
    d, j = cKDTree(samples.points).query(q, distance_upper_bound=0.004)
    ok = np.isfinite(d)
    qq, m, nn = q[ok], samples.points[j[ok]], samples.normals[j[ok]]
    A = np.hstack([np.cross(qq, nn), nn])
    b = -np.einsum("ij,ij->i", qq - m, nn)
    assert pairs == ok.sum() > 50
    assert np.allclose(AtA, A.T @ A) and np.allclose(Atb, A.T @ b) and np.isclose(ss, b @ b)


@given(seeds, st.integers(2, 500), st.booleans(), st.booleans())
@settings(max_examples=40, deadline=None)
def test_vfh_counts_are_the_numpy_binning(seed, n, own_centroid, normalize_distances):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(n, 3)) * 0.05 + [0, 0, 0.5]
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    c = points.mean(axis=0) if own_centroid else points[0] + 0.01
    cn = normals.mean(axis=0) if own_centroid else normals[0]
    got = vfh_histogram(points, normals, centroid=None if own_centroid else c,
                        centroid_normal=None if own_centroid else cn, normalize_bins=own_centroid,
                        size_component=True, normalize_distances=normalize_distances)
    f, ok = pair_features(c[None], cn[None], points, normals)
    f = f[ok]
    counts = [np.bincount(angle_bin(f[:, p], 45), minlength=45) for p in range(3)]
    scale = np.linalg.norm(points - c, axis=1).max()
    raw = np.floor(45 * (f[:, 3] / scale)) if normalize_distances else np.rint(f[:, 3] * 100)
    counts.append(np.bincount(np.clip(raw, 0, 44).astype(int), minlength=45))
    d = -c / np.sqrt(c @ c + (1.0 if own_centroid else 0.0))
    alpha = (normals @ d + 1.0) * 0.5
    counts.append(np.bincount(np.clip(np.floor(alpha * 128), 0, 127).astype(int), minlength=128))
    expected = np.concatenate(counts).astype(float)
    if own_centroid:
        expected[:180] *= 100.0 / (n - 1)
        expected[180:] *= 100.0 / n
    assert np.allclose(got, expected, rtol=1e-12)


@given(seeds, st.integers(1, 300), st.floats(0.05, 0.6))
@settings(max_examples=30, deadline=None)
def test_a_subset_of_neighbourhoods_is_the_search_on_the_subset(seed, n, radius):
    rng = np.random.default_rng(seed)
    points = rng.uniform(0, 1, (n, 3))
    keep = rng.random(n) < 0.6
    sub = Neighbourhoods.of(points, radius, by_distance=False).subset(keep)
    fresh = Neighbourhoods.of(points[keep], radius, by_distance=False)
    assert np.array_equal(sub.counts, fresh.counts)
    for i in range(int(keep.sum())):
        found = sub.index[sub.start[i]:sub.start[i + 1]]
        assert sorted(found) == sorted(fresh.index[fresh.start[i]:fresh.start[i + 1]])


def test_cvfh_with_the_clouds_own_neighbourhoods_is_cvfh_without(box_cloud):
    params = DepthSettings().describe_params(box_cloud)
    assert box_cloud.neighbourhoods_at(params.cvfh.cluster_tolerance) is not None
    bare = OrientedCloud(box_cloud.points, box_cloud.normals, box_cloud.curvature, box_cloud.leaf)
    assert np.allclose(describe(box_cloud, "cvfh", params), describe(bare, "cvfh", params), atol=1e-9)


def test_icp_on_a_plane_moves_only_along_its_normal():
    """A flat patch leaves the slide and the spin free: the least-norm update moves the model
    along the normal and nowhere else, instead of by the rounding noise of the free directions."""
    from fd_active_recog.depth.icp import IcpParams, icp_point_to_plane

    rng = np.random.default_rng(5)
    xy = rng.uniform(-0.05, 0.05, (6000, 2))
    tilt = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    e1 = np.cross(tilt, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(tilt, e1)
    plane = xy[:, :1] * e1 + xy[:, 1:] * e2
    samples = SurfaceSamples.from_points(plane, np.tile(tilt, (6000, 1)), area=0.01)
    observed = plane[rng.choice(6000, 700, replace=False)] + 0.002 * tilt
    T, before, after = icp_point_to_plane(samples, observed, np.eye(4), IcpParams())
    assert before == pytest.approx(0.002, rel=1e-6) and after < 1e-9
    assert np.allclose(T[:3, 3], 0.002 * tilt, atol=1e-7)
    assert np.allclose(T[:3, :3], np.eye(3), atol=1e-7)
