"""SHOT (fd_active_recog.depth.shot): shape, unit rows or PCL's NaN rows, a right-handed orthonormal frame,
invariance under a rigid motion, a plane's cosine bins, and a line-by-line transliteration of PCL 1.13's
getLocalRF / interpolateSingleChannel that the vectorised code must reproduce."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from fd_active_recog.depth import shot
from fd_active_recog.depth.shot import SHOT_BINS, shot_histograms, shot_local_frames

RADIUS = 0.03  # ~35 neighbours on the height fields below


def height_field(seed: int, n: int = 500, half: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """n points of a random smooth, non-symmetric surface z = f(x, y) over a square, with unit normals."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-half, half, (n, 2))
    k = rng.normal(size=(4, 2)) * 25
    phase = rng.uniform(0, 2 * np.pi, 4)
    amp = rng.uniform(0.005, 0.015, 4)
    arg = xy @ k.T + phase  # (n, 4)
    z = np.sin(arg) @ amp
    grad = (np.cos(arg) * amp) @ k  # (n, 2)
    normals = np.c_[-grad, np.ones(n)]
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    return np.c_[xy, z], normals


def nan_rows(a: np.ndarray) -> np.ndarray:
    return np.isnan(a.reshape(len(a), -1)).all(axis=1)


# ---- shape, norm, NaN ---------------------------------------------------------------------------------------


def test_shape_and_dtype():
    points, normals = height_field(0)
    hist = shot_histograms(points, normals, RADIUS)
    assert SHOT_BINS == 352
    assert hist.shape == (500, 352) and hist.dtype == np.float64
    frames = shot_local_frames(points, RADIUS)
    assert frames.shape == (500, 3, 3) and frames.dtype == np.float64
    assert shot_histograms(points[:0], normals[:0], RADIUS).shape == (0, 352)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(20, 400), radius=st.sampled_from([0.01, 0.02, 0.04]))
def test_rows_are_unit_or_nan_where_pcl_writes_nan(seed, n, radius):
    points, normals = height_field(seed, n)
    hist = shot_histograms(points, normals, radius)
    nan = nan_rows(hist)
    assert (np.isnan(hist).any(axis=1) == nan).all()  # a row is all NaN or has no NaN
    np.testing.assert_allclose(np.linalg.norm(hist[~nan], axis=1), 1.0, atol=1e-12)
    assert (hist[~nan] >= -1e-12).all()
    # PCL: NaN iff fewer than 5 other points within the radius (FLANN's float32 distance < r^2; keep off it).
    tree = cKDTree(points)
    inside = np.array([len(x) for x in tree.query_ball_point(points, radius * (1 - 1e-5))]) - 1
    around = np.array([len(x) for x in tree.query_ball_point(points, radius * (1 + 1e-5))]) - 1
    assert not nan[inside >= 5].any()
    assert nan[around < 5].all()
    np.testing.assert_array_equal(nan_rows(shot_local_frames(points, radius)), nan)


def test_non_finite_points_and_isolated_points_give_nan_rows():
    points, normals = height_field(1, 300)
    points[7] = np.nan
    points = np.vstack([points, [[5.0, 5.0, 5.0]]])  # far from everything
    normals = np.vstack([normals, [[0.0, 0.0, 1.0]]])
    hist = shot_histograms(points, normals, RADIUS)
    assert nan_rows(hist)[[7, 300]].all()
    clean = np.delete(np.arange(301), [7, 300])
    expected = shot_histograms(points[clean], normals[clean], RADIUS)
    np.testing.assert_allclose(hist[clean], expected, atol=1e-12)  # the NaN point is left out of everyone's neighbours


def test_neighbours_with_nan_normals_are_skipped():
    points, normals = height_field(2, 300)
    normals[::3] = np.nan
    hist = shot_histograms(points, normals, RADIUS)
    nan = nan_rows(hist)
    np.testing.assert_allclose(np.linalg.norm(hist[~nan], axis=1), 1.0, atol=1e-12)
    assert (~nan).sum() > 250  # the frame does not use normals, so these points are still described


def test_a_given_tree_gives_the_same_result():
    points, normals = height_field(3)
    tree = cKDTree(points)
    np.testing.assert_array_equal(shot_histograms(points, normals, RADIUS, tree),
                                  shot_histograms(points, normals, RADIUS))
    with pytest.raises(ValueError):
        shot_histograms(points, normals, RADIUS, cKDTree(points[:-1]))


def test_blocks_of_points_give_the_same_result(monkeypatch):
    points, normals = height_field(9, 400)
    points[10] = points[11]  # a duplicate across the blocks' bookkeeping
    whole = shot_histograms(points, normals, RADIUS)
    whole_frames = shot_local_frames(points, RADIUS)
    monkeypatch.setattr(shot, "_CHUNK", 37)  # bounded memory: the cloud searched in blocks of feature points
    np.testing.assert_allclose(shot_histograms(points, normals, RADIUS), whole, atol=1e-12)
    np.testing.assert_allclose(shot_local_frames(points, RADIUS), whole_frames, atol=1e-12)


# ---- local reference frame --------------------------------------------------------------------------------


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_frames_are_right_handed_and_orthonormal(seed):
    points, _ = height_field(seed, 300)
    frames = shot_local_frames(points, RADIUS)
    ok = ~nan_rows(frames)
    assert ok.sum() > 250
    f = frames[ok]
    np.testing.assert_allclose(f @ f.transpose(0, 2, 1), np.broadcast_to(np.eye(3), f.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(f), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(f[:, 0], f[:, 1]), f[:, 2], atol=1e-12)


def test_frame_axes_turn_to_the_majority_of_neighbours():
    # A paraboloid cap opening upwards: at the apex every neighbour lies above the tangent plane, so z is +z;
    # x lies along the long side of an elongated patch and points to where most neighbours are.
    rng = np.random.default_rng(4)
    xy = rng.uniform(-1, 1, (600, 2)) * [0.03, 0.01]
    xy = xy[(xy[:, 0] > -0.01) | (rng.uniform(size=600) < 0.3)]  # fewer points at negative x
    xy[0] = 0
    points = np.c_[xy, 3.0 * (xy**2).sum(axis=1)]
    frame = shot_local_frames(points, 0.035)[0]
    assert frame[2] @ [0, 0, 1] > 0.99
    assert frame[0] @ [1, 0, 0] > 0.99
    moved = shot_local_frames(-points, 0.035)[0]  # point reflection: the axes follow the neighbours
    assert moved[2] @ [0, 0, -1] > 0.99 and moved[0] @ [-1, 0, 0] > 0.99


# ---- invariance ---------------------------------------------------------------------------------------------


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_invariant_under_a_rigid_motion(seed):
    """Rotate and translate points and normals. The inputs are rounded to float32 as PCL stores them, which moves
    each offset by ~1e-8 m; a frame whose two largest eigenvalues almost coincide (an ambiguous x axis) turns
    by up to ~1e-4 under that, and a vote on a bin boundary may jump: those points are left out."""
    points, normals = height_field(seed)
    rng = np.random.default_rng(seed)
    rot = Rotation.random(random_state=rng).as_matrix()
    shift = rng.uniform(-0.5, 0.5, 3)
    frames = shot_local_frames(points, RADIUS)
    hist = shot_histograms(points, normals, RADIUS)
    moved_frames = shot_local_frames(points @ rot.T + shift, RADIUS)
    moved_hist = shot_histograms(points @ rot.T + shift, normals @ rot.T, RADIUS)
    nan = nan_rows(hist)
    np.testing.assert_array_equal(nan_rows(moved_hist), nan)
    frame_err = np.abs(moved_frames - frames @ rot.T).reshape(len(points), -1).max(axis=1)
    hist_err = np.abs(moved_hist - hist).max(axis=1)
    stable = ~nan & (frame_err < 1e-5)
    assert stable.sum() >= 0.95 * (~nan).sum()
    assert np.median(hist_err[~nan]) < 1e-6
    assert (hist_err[stable] < 1e-5).mean() >= 0.99


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), signs=st.sampled_from([(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)]))
def test_invariant_under_a_rigid_motion_exact_in_float32(seed, signs):
    """A half turn about a coordinate axis and a dyadic translation of points on a 2^-20 m grid move nothing by
    rounding (PCL's float32 sums, dx^2 + dy^2 + dz^2 and Eigen's dot, only see their terms change sign in pairs),
    so every histogram is unchanged up to float64 rounding."""
    points, normals = height_field(seed)
    points = np.round(points * 2**20) / 2**20
    rot = np.diag(np.array(signs, dtype=float))
    shift = np.array([0.25, -0.375, 0.5])
    hist = shot_histograms(points, normals, RADIUS)
    moved = shot_histograms(points @ rot.T + shift, normals @ rot.T, RADIUS)
    np.testing.assert_array_equal(nan_rows(moved), nan_rows(hist))
    ok = ~nan_rows(hist)
    np.testing.assert_allclose(moved[ok], hist[ok], atol=1e-9)


# ---- the plane --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [5, 6])
def test_a_plane_votes_only_in_the_cosine_one_bins(seed):
    rng = np.random.default_rng(seed)
    rot = Rotation.random(random_state=rng).as_matrix()
    points = np.c_[rng.uniform(-0.1, 0.1, (500, 2)), np.zeros(500)] @ rot.T + [0.1, 0.2, 0.6]
    plane_normal = rot[:, 2]
    frames = shot_local_frames(points, RADIUS)
    ok = ~nan_rows(frames)
    assert ok.sum() > 450
    along = frames[ok, 2] @ plane_normal  # on a plane the frame's z is +-the normal, its sign left to rounding
    np.testing.assert_allclose(np.abs(along), 1.0, atol=1e-9)
    per_volume = shot_histograms(points, np.tile(plane_normal, (500, 1)), RADIUS)[ok].reshape(-1, 32, 11)
    # cos = +1: bin (1 + 1) * 10 / 2 = 10, the last of each volume's 11; cos = -1: bin 0.
    up, down = along > 0, along < 0
    assert up.any() and down.any()
    # (up to the float32 rounding of the normals, |n| = 1 +- 1e-7, which leaves ~1e-7 of a vote next door)
    assert per_volume[up][:, :, :10].max() < 1e-6
    assert per_volume[down][:, :, 1:].max() < 1e-6
    assert (per_volume[up][:, :, 10].sum(axis=1) > 1).all() and (per_volume[down][:, :, 0].sum(axis=1) > 1).all()


# ---- a line-by-line transliteration of PCL -------------------------------------------------------------------

RAD_45, RAD_90, RAD_135, RAD_PI_7_8 = math.pi / 4, math.pi / 2, 3 * math.pi / 4, 7 * math.pi / 8


def pcl_neighbours(p32: np.ndarray, i: int, radius: float) -> tuple[list[int], list[float]]:
    """FLANN's sorted radius search: float32 squared distance < float32(r^2), by (distance, index)."""
    d = p32[i] - p32  # float32
    d2 = (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) + d[:, 2] * d[:, 2]
    idx = np.flatnonzero(d2 < np.float32(radius * radius))
    idx = idx[np.lexsort((idx, d2[idx]))]
    return idx.tolist(), d2[idx].astype(np.float64).tolist()


def pcl_local_rf(p32: np.ndarray, i: int, radius: float) -> np.ndarray:
    """SHOTLocalReferenceFrameEstimation::getLocalRF, statement by statement."""
    indices, sqr_dists = pcl_neighbours(p32, i, radius)
    vij, cov, total = [], np.zeros((3, 3)), 0.0
    for j, d2 in zip(indices, sqr_dists, strict=True):
        if (p32[j] == p32[i]).all():
            continue
        v = (p32[j] - p32[i]).astype(np.float64)
        vij.append(v)
        w = radius - math.sqrt(d2)
        cov += w * np.outer(v, v)
        total += w
    if len(vij) < 5:
        return np.full((3, 3), np.nan)
    _, vecs = np.linalg.eigh(cov / total)
    axes = [vecs[:, 2].copy(), vecs[:, 0].copy()]
    for a in axes:
        plus = sum(1 for v in vij if v @ a >= 0)
        plus = 2 * plus - len(vij)
        if plus == 0:
            median = len(vij) // 2
            for k in range(-2, 3):
                if vij[median - k] @ a > 0:
                    plus += 1
            if plus < 3:
                a *= -1
        elif plus < 0:
            a *= -1
    x, z = axes
    return np.array([x, np.cross(z, x), z])


def dot4f(a: np.ndarray, b: np.ndarray) -> float:
    """Eigen's SSE Vector4f dot in float32: (a0 b0 + a2 b2) + (a1 b1 + a3 b3), a3 = b3 = 0."""
    p = a.astype(np.float32) * b.astype(np.float32)
    return float((p[0] + p[2]) + (p[1] + np.float32(0)))


def pcl_shot(p32: np.ndarray, n32: np.ndarray, i: int, radius: float, frame: np.ndarray) -> np.ndarray:
    """SHOTEstimation::computePointSHOT with createBinDistanceShape and interpolateSingleChannel."""
    indices, sqr_dists = pcl_neighbours(p32, i, radius)
    if len(indices) < 5 or not np.isfinite(frame).all():
        return np.full(352, np.nan)
    # pcl::ReferenceFrame holds float32 rows; getLocalRF's y = z x x is a float32 cross product.
    fx, fz = frame[0].astype(np.float32), frame[2].astype(np.float32)
    fy = np.array([fz[1] * fx[2] - fz[2] * fx[1], fz[2] * fx[0] - fz[0] * fx[2], fz[0] * fx[1] - fz[1] * fx[0]])
    frame = (fx, fy, fz)
    shot = np.zeros(352)
    nr_bins = 10
    r1_2, r1_4, r3_4 = radius / 2, radius / 4, radius * 3 / 4
    for j, d2 in zip(indices, sqr_dists, strict=True):
        if not np.isfinite(n32[j]).all():
            continue
        cosine = min(max(dot4f(n32[j], frame[2]), -1.0), 1.0)
        bin_distance = ((1.0 + cosine) * nr_bins) / 2
        delta = p32[j] - p32[i]
        distance = math.sqrt(d2)
        if abs(distance) < 1e-15:
            continue
        x, y, z = (dot4f(delta, frame[k]) for k in range(3))
        x, y, z = (0.0 if abs(c) < 1e-30 else c for c in (x, y, z))
        bit4 = 1 if (y > 0 or (y == 0.0 and x < 0)) else 0
        bit3 = (1 - bit4) if (x > 0 or (x == 0.0 and y > 0)) else bit4
        desc = ((bit4 << 3) + (bit3 << 2)) << 1
        if x * y > 0 or x == 0.0:
            desc += 0 if abs(x) >= abs(y) else 4
        else:
            desc += 4 if abs(x) > abs(y) else 0
        desc += 1 if z > 0 else 0
        desc += 2 if distance > r1_2 else 0
        step = math.floor(bin_distance + 0.5)
        volume = desc * (nr_bins + 1)
        bin_distance -= step
        weight = 1 - abs(bin_distance)
        if bin_distance > 0:
            shot[volume + (step + 1) % nr_bins] += bin_distance
        else:
            shot[volume + (step - 1 + nr_bins) % nr_bins] += -bin_distance
        if distance > r1_2:
            rd = (distance - r3_4) / r1_2
            if distance > r3_4:
                weight += 1 - rd
            else:
                weight += 1 + rd
                shot[(desc - 2) * (nr_bins + 1) + step] -= rd
        else:
            rd = (distance - r1_4) / r1_2
            if distance < r1_4:
                weight += 1 + rd
            else:
                weight += 1 - rd
                shot[(desc + 2) * (nr_bins + 1) + step] += rd
        inclination = math.acos(min(max(z / distance, -1.0), 1.0))
        if inclination > RAD_90 or (abs(inclination - RAD_90) < 1e-30 and z <= 0):
            idist = (inclination - RAD_135) / RAD_90
            if inclination > RAD_135:
                weight += 1 - idist
            else:
                weight += 1 + idist
                shot[(desc + 1) * (nr_bins + 1) + step] -= idist
        else:
            idist = (inclination - RAD_45) / RAD_90
            if inclination < RAD_45:
                weight += 1 + idist
            else:
                weight += 1 - idist
                shot[(desc - 1) * (nr_bins + 1) + step] += idist
        if y != 0.0 or x != 0.0:
            azimuth = math.atan2(y, x)
            sel = desc >> 2
            ad = (azimuth - (-RAD_PI_7_8 + RAD_45 * sel)) / RAD_45
            ad = max(-0.5, min(ad, 0.5))
            if ad > 0:
                weight += 1 - ad
                shot[((desc + 4) % 32) * (nr_bins + 1) + step] += ad
            else:
                weight += 1 + ad
                shot[((desc - 4 + 32) % 32) * (nr_bins + 1) + step] -= ad
        shot[volume + step] += weight
    return shot / math.sqrt(float(shot @ shot))


def transliteration_cloud(kind: str) -> tuple[np.ndarray, np.ndarray]:
    if kind == "plane":  # z = 0 exactly: every offset is orthogonal to the normal axis, PCL's ">= 0" decides
        rng = np.random.default_rng(12)
        return np.c_[rng.uniform(-0.06, 0.06, (160, 2)), np.zeros(160)], np.tile([0.0, 0.0, 1.0], (160, 1))
    return height_field(int(kind), 160, half=0.06)


@pytest.mark.parametrize("kind", ["7", "8", "plane"])
def test_matches_a_transliteration_of_pcl(kind):
    points, normals = transliteration_cloud(kind)
    points[5] = points[4]  # a duplicate: PCL leaves it out of the frame and of the histogram
    normals[11] = np.nan
    p32 = points.astype(np.float32)
    n32 = normals.astype(np.float32)
    frames = shot_local_frames(points, RADIUS)
    hist = shot_histograms(points, normals, RADIUS)
    for i in range(len(points)):
        frame = pcl_local_rf(p32, i, RADIUS)
        np.testing.assert_allclose(frames[i], frame, atol=1e-12, err_msg=f"frame {i}")
        np.testing.assert_allclose(hist[i], pcl_shot(p32, n32, i, RADIUS, frame), atol=1e-12, err_msg=f"point {i}")


def test_a_neighbour_at_exactly_the_radius_is_not_one():
    # FLANN keeps squared distances strictly below r^2: with the four points at exactly 0.25 m left out, the
    # origin has 4 neighbours, too few for a frame; a hair more radius gives it 8.
    near = [[0.125, 0, 0], [-0.125, 0, 0], [0, 0.125, 0], [0, -0.125, 0]]
    at_radius = [[0.25, 0, 0], [0, 0.25, 0], [-0.25, 0, 0], [0, 0, 0.25]]
    points = np.array([[0.0, 0, 0], *near, *at_radius])
    normals = np.tile([0.0, 0, 1], (len(points), 1))
    assert nan_rows(shot_local_frames(points, 0.25))[0]
    assert nan_rows(shot_histograms(points, normals, 0.25))[0]
    assert not nan_rows(shot_local_frames(points, 0.25 + 1e-7))[0]
