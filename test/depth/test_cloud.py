"""Depth views to oriented clouds: z-buffer, back-projection, voxel grid, outliers, normals."""

import numpy as np
import pytest
import trimesh
from depth_helpers import CAMERA, depth_view, rotation
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fd_active_recog.depth.cloud import (
    Neighbourhoods,
    back_project,
    cloud_from_depth,
    estimate_normals,
    remove_outliers,
    voxel_downsample,
)
from fd_active_recog.errors import ImageError
from fd_active_recog.objects.render import rasterize_depth, rasterize_silhouette


def test_depth_of_a_fronto_parallel_face_is_its_distance_and_covers_its_silhouette():
    mesh = trimesh.creation.box((0.1, 0.1, 0.1))
    V = mesh.vertices + [0.0, 0.0, 0.5]
    depth = rasterize_depth(V, mesh.faces, CAMERA)
    assert np.allclose(depth[depth > 0], 0.45, atol=1e-6)
    assert np.array_equal(depth > 0, rasterize_silhouette(V, mesh.faces, CAMERA, closed=True) > 0)


def test_depth_is_the_nearest_surface():
    sphere = trimesh.creation.icosphere(3, radius=0.05)
    depth = rasterize_depth(sphere.vertices + [0, 0, 0.4], sphere.faces, CAMERA)
    assert depth[depth > 0].min() == pytest.approx(0.35, abs=1e-3)
    assert depth[depth > 0].max() <= 0.4 + 1e-6


@given(st.floats(0.2, 2.0), st.floats(-0.1, 0.1), st.floats(-0.1, 0.1))
@settings(max_examples=30, deadline=None)
def test_back_projection_inverts_projection(z, x, y):
    depth = np.zeros((CAMERA.height, CAMERA.width), np.float32)
    u, v = CAMERA.project(np.array([[x * z, y * z, z]]))[0]
    r, c = int(round(v)), int(round(u))
    if not (0 <= r < CAMERA.height and 0 <= c < CAMERA.width):
        return
    depth[r, c] = z
    p = back_project(depth, CAMERA)[0]
    assert CAMERA.project(p[None])[0] == pytest.approx([c, r], abs=1e-6)
    assert p[2] == pytest.approx(z, rel=1e-6)


def test_voxel_grid_keeps_one_centroid_per_occupied_voxel(rng):
    pts = rng.uniform(0, 0.1, (2000, 3))
    out = voxel_downsample(pts, 0.02)
    cells = np.floor(pts / 0.02).astype(int)
    assert len(out) == len(np.unique(cells, axis=0))
    first = np.all(cells == cells[0], axis=1)
    assert np.any(np.all(np.isclose(out, pts[first].mean(axis=0)), axis=1))


def test_outlier_removal_drops_far_points_only(rng):
    pts = rng.normal(0, 0.01, (500, 3))
    far = np.array([[1.0, 1.0, 1.0], [-1.0, 0.5, 0.2]])
    kept = remove_outliers(np.vstack([pts, far]), 16, 2.5)
    assert not any(np.allclose(k, f) for k in kept for f in far)
    assert len(kept) >= 480


def test_normals_of_a_plane_face_the_viewpoint_with_zero_curvature(rng):
    xy = rng.uniform(-0.05, 0.05, (800, 2))
    pts = np.column_stack([xy, np.full(800, 0.5)])
    n, c = estimate_normals(pts, 0.01)
    assert np.allclose(n, [0, 0, -1], atol=1e-6)  # the camera at the origin is on the -z side
    assert np.allclose(c, 0, atol=1e-9)


def test_neighbourhoods_are_sorted_with_the_point_itself_first(rng):
    pts = rng.uniform(0, 0.1, (300, 3))
    nb = Neighbourhoods.of(pts, 0.03)
    for i in range(0, 300, 37):
        sl = slice(nb.start[i], nb.start[i + 1])
        assert nb.index[sl][0] == i
        assert np.all(np.diff(nb.sq_distance[sl]) >= 0)
        brute = np.nonzero(np.linalg.norm(pts - pts[i], axis=1) <= 0.03)[0]
        assert set(nb.index[sl]) == set(brute)


def test_cloud_of_a_box_view_has_hundreds_of_oriented_points(box_cloud):
    assert 300 <= len(box_cloud) <= 3000
    # Normals face the camera at the origin.
    assert np.all(np.einsum("ij,ij->i", -box_cloud.points, box_cloud.normals) > 0)


@pytest.mark.parametrize("depth, message", [
    (np.full((240, 320), np.nan, np.float32), "valid object points"),
    (np.zeros((240, 320), np.float32), "valid object points"),
    (np.ones((100, 100), np.float32), "camera is 320x240"),
    (np.ones((240, 320), np.uint16), "float metres"),
])
def test_unusable_depth_is_a_clear_error(depth, message):
    with pytest.raises(ImageError, match=message):
        cloud_from_depth(depth, CAMERA)


def test_mask_selects_the_object_pixels():
    mesh = trimesh.creation.box((0.1, 0.1, 0.1))
    depth = depth_view(mesh, rotation(1))
    mask = np.zeros(depth.shape, bool)
    mask[:, : CAMERA.width // 2] = True
    full, half = back_project(depth, CAMERA), back_project(depth, CAMERA, mask)
    assert 0 < len(half) < len(full)
    assert np.all(half[:, 0] < 0.001 + full[:, 0].max())


@given(st.integers(1, 6), st.integers(0, 2**32 - 1), st.booleans())
@settings(max_examples=40, deadline=None)
def test_back_projection_of_a_mask_and_stride_keeps_exactly_the_pixels_it_selects(stride, seed, masked):
    """The bounding-box crop is the whole-image scan: the same pixels, in row-major order."""
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.3, 1.0, (CAMERA.height, CAMERA.width)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.2] = np.nan
    depth[rng.random(depth.shape) < 0.1] = 0.0
    keep = np.isfinite(depth) & (depth > 0)
    mask = None
    if masked:
        mask = np.zeros(depth.shape, bool)
        r, c = rng.integers(0, CAMERA.height), rng.integers(0, CAMERA.width)
        mask[r:r + rng.integers(0, 200), c:c + rng.integers(0, 300)] = True
        keep &= mask
    grid = np.zeros_like(keep)
    grid[::stride, ::stride] = True
    rows, cols = np.nonzero(keep & grid)
    z = depth[rows, cols].astype(float)
    expected = np.column_stack([(cols - CAMERA.cx) / CAMERA.fx * z, (rows - CAMERA.cy) / CAMERA.fy * z, z])
    assert np.array_equal(back_project(depth, CAMERA, mask, stride), expected)


@given(st.integers(1, 400), st.floats(0.01, 0.6), st.integers(0, 2**32 - 1), st.booleans())
@settings(max_examples=60, deadline=None)
def test_grid_neighbourhoods_are_the_kd_trees(n, radius, seed, coarse):
    """The compiled grid search finds the same neighbours as cKDTree's, and its covariances are
    the two-pass ones, duplicates and ties included."""
    from scipy.spatial import cKDTree

    from fd_active_recog.depth.neighbour_kernel import neighbourhood_covariances, radius_neighbours

    rng = np.random.default_rng(seed)
    points = rng.normal(size=(n, 3)) * rng.uniform(0.05, 1.0, 3)
    if coarse:
        points = np.round(points, 1)  # coincident points and exact ties at the radius
    cells = np.prod(np.floor(np.ptp(points, axis=0) / radius) + 1)
    assume(cells <= 2e6)  # the kernel itself has no limit; the test's memory has
    start, index, sq = radius_neighbours(points, radius)
    tree = cKDTree(points)
    for i, expected in enumerate(tree.query_ball_point(points, radius * (1 + 1e-12))):
        found = index[start[i]:start[i + 1]]
        # At exactly the radius the two tests may round apart: only such points may differ.
        differ = set(found.tolist()) ^ set(expected)
        assert all(abs(np.linalg.norm(points[j] - points[i]) - radius) < 1e-9 for j in differ)
        assert np.allclose(sq[start[i]:start[i + 1]], ((points[found] - points[i]) ** 2).sum(axis=1))
    cov = neighbourhood_covariances(points, start, index)
    for i in rng.choice(n, min(n, 20), replace=False):
        q = points[index[start[i]:start[i + 1]]]
        assert np.allclose(cov[i], np.cov(q.T, bias=True).reshape(3, 3), atol=1e-12)


def test_the_grid_is_not_used_where_it_would_be_huge():
    from fd_active_recog.depth.neighbour_kernel import grid_suits

    points = np.array([[0.0, 0.0, 0.0], [10.0, 10.0, 10.0]])
    assert not grid_suits(points, 0.001)  # 10^12 cells for two points: the KD-tree path
    assert not grid_suits(points, 0.0) and not grid_suits(points, float("nan"))
    nb = Neighbourhoods.of(points, 0.001)  # still answers, through cKDTree
    assert nb.counts.tolist() == [1, 1]


def test_a_mask_of_another_size_is_a_clear_error_and_any_nonzero_mask_value_selects():
    depth = np.full((CAMERA.height, CAMERA.width), 0.5, np.float32)
    with pytest.raises(ImageError, match="mask"):
        back_project(depth, CAMERA, np.ones((10, 10), bool))
    mask = np.zeros(depth.shape, np.int32)
    mask[100:110, 200:210] = 256  # not 0/1: still "inside", as a boolean mask reads it
    assert len(back_project(depth, CAMERA, mask)) == 100


def test_the_grid_kernel_refuses_what_it_cannot_index():
    from fd_active_recog.depth.neighbour_kernel import radius_neighbours

    for points, radius in ((np.zeros((3, 3)), 0.0), (np.array([[0.0, np.nan, 0.0]]), 0.1)):
        with pytest.raises(ValueError, match="finite"):
            radius_neighbours(points, radius)
