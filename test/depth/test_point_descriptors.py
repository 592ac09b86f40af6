"""PFH, FPFH, VFH and CVFH as PCL 1.13 defines them: bin layout, normalisation, invariances."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fd_active_recog.depth.cloud import Neighbourhoods, OrientedCloud
from fd_active_recog.depth.descriptors import DescribeParams, Descriptor, describe, view_signatures
from fd_active_recog.depth.pfh import fpfh_histograms, pair_features, pfh_histograms
from fd_active_recog.depth.vfh import CvfhParams, cvfh_histograms, vfh_histogram

unit = st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1)
point = st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3)


@given(point, unit, point, unit)
@settings(max_examples=200, deadline=None)
def test_pair_features_do_not_depend_on_the_order_of_the_pair(p1, n1, p2, n2):
    p1, p2 = np.array([p1]), np.array([p2])
    n1, n2 = np.array([n1]) / np.linalg.norm(n1), np.array([n2]) / np.linalg.norm(n2)
    a, ok_a = pair_features(p1, n1, p2, n2)
    b, ok_b = pair_features(p2, n2, p1, n1)
    assert ok_a[0] == ok_b[0]
    a1, a2 = abs(n1 @ (p2 - p1).T)[0, 0], abs(n2 @ (p2 - p1).T)[0, 0]
    if ok_a[0] and abs(a1 - a2) > 1e-6:  # exact ties pick the first point as the frame's source
        assert a == pytest.approx(b, abs=1e-9)
    if ok_a[0]:
        assert -np.pi <= a[0, 0] <= np.pi and abs(a[0, 1]) <= 1 + 1e-12 and abs(a[0, 2]) <= 1 + 1e-12


def test_pair_features_of_coincident_points_are_undefined():
    p, n = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])
    f, ok = pair_features(p, n, p, n)
    assert not ok[0] and np.all(f == 0)


def _moved(cloud: OrientedCloud, seed: int) -> OrientedCloud:
    R = Rotation.random(random_state=seed).as_matrix()
    return OrientedCloud(cloud.points @ R.T + [0.1, -0.2, 0.3], cloud.normals @ R.T, cloud.curvature, cloud.leaf)


def test_pfh_and_fpfh_sum_to_100_per_histogram_and_survive_a_rigid_motion(box_cloud):
    r = 3.0 * box_cloud.leaf
    nb = Neighbourhoods.of(box_cloud.points, r)
    pfh = pfh_histograms(box_cloud.points, box_cloud.normals, nb)
    fpfh = fpfh_histograms(box_cloud.points, box_cloud.normals, nb)
    assert pfh.shape == (len(box_cloud), 125) and fpfh.shape == (len(box_cloud), 33)
    assert np.allclose(fpfh.reshape(-1, 3, 11).sum(axis=2), 100.0)
    assert np.all(pfh.sum(axis=1) <= 100.0 + 1e-9)
    assert np.median(pfh.sum(axis=1)) == pytest.approx(100.0)
    moved = _moved(box_cloud, 5)
    nb2 = Neighbourhoods.of(moved.points, r)
    assert np.allclose(fpfh_histograms(moved.points, moved.normals, nb2), fpfh, atol=1e-6)
    assert np.allclose(pfh_histograms(moved.points, moved.normals, nb2), pfh, atol=1e-6)


def test_vfh_has_pcl_layout_and_normalisation(box_cloud):
    h = vfh_histogram(box_cloud.points, box_cloud.normals)
    n = len(box_cloud)
    assert h.shape == (308,)
    for part in range(3):
        assert h[45 * part:45 * (part + 1)].sum() == pytest.approx(100.0 * n / (n - 1))
    assert np.all(h[135:180] == 0)  # the size component is off by default, as in PCL
    assert h[180:].sum() == pytest.approx(100.0)
    # PCL 1.13 bins the cosines f2, f3 with the angle formula: only the middle third is used.
    assert np.all(h[45:45 + 15] == 0) and np.all(h[45 + 30:90] == 0)


def test_vfh_sees_the_viewpoint_but_not_a_rotation_about_it(box_cloud):
    h = vfh_histogram(box_cloud.points, box_cloud.normals)
    Rz = Rotation.from_rotvec([0, 0, 0.7]).as_matrix()
    rolled = vfh_histogram(box_cloud.points @ Rz.T, box_cloud.normals @ Rz.T)
    assert np.allclose(rolled, h, atol=1e-6)
    tilted = vfh_histogram(box_cloud.points, box_cloud.normals, viewpoint=np.array([0.3, 0.0, 0.0]))
    assert not np.allclose(tilted[180:], h[180:])


def test_cvfh_finds_the_faces_of_a_box_and_counts_points(box_cloud):
    params = CvfhParams.for_leaf(box_cloud.leaf)
    h = cvfh_histograms(box_cloud.points, box_cloud.normals, box_cloud.curvature, params)
    assert 2 <= len(h) <= 3  # a box seen from a generic direction shows two or three faces
    n = len(box_cloud)
    # Bins are counts (normalize_bins false): each part holds every point once.
    assert np.allclose(h[:, :45].sum(axis=1), n, atol=1)
    assert np.allclose(h[:, 135:180].sum(axis=1), n, atol=1)
    assert np.allclose(h[:, 180:].sum(axis=1), n)


def test_cvfh_without_smooth_regions_falls_back_to_one_vfh(box_cloud):
    params = CvfhParams(min_points=10**6)
    h = cvfh_histograms(box_cloud.points, box_cloud.normals, box_cloud.curvature, params)
    assert h.shape == (1, 308)


@pytest.mark.parametrize("name", [d.value for d in Descriptor])
def test_view_signatures_have_the_descriptor_size(box_cloud, name):
    params = DescribeParams.for_cloud(box_cloud, 3.0)
    rows = describe(box_cloud, name, params)
    sig = view_signatures(box_cloud, name, params)
    assert rows.shape[1] == sig.shape[1] == Descriptor(name).bins
    if Descriptor(name).is_local:
        assert len(rows) == len(box_cloud) and sig.shape[0] == 1
    assert np.isfinite(sig).all()


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=30, deadline=None)
def test_pair_features_match_their_definition(seed):
    """The compiled pair features are pcl::computePairFeatures written out: the frame (u, v, w)
    at the source whose normal is closer to the line, f1 = atan2(w.t, u.t), f2 = v.t, f3 = u.d/|d|
    with d towards the target, f4 = |d|."""
    rng = np.random.default_rng(seed)
    p1, p2 = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    n1, n2 = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    n1 /= np.linalg.norm(n1, axis=1)[:, None]
    n2 /= np.linalg.norm(n2, axis=1)[:, None]
    p2[:5] = p1[:5]  # coincident: undefined
    f, ok = pair_features(p1, n1, p2, n2)
    assert not ok[:5].any() and np.all(f[:5] == 0) and ok[5:].all()
    for k in range(5, 200):
        d = p2[k] - p1[k]
        a1, a2 = n1[k] @ d / np.linalg.norm(d), n2[k] @ d / np.linalg.norm(d)
        if np.arccos(min(abs(a1), 1.0)) > np.arccos(min(abs(a2), 1.0)):
            u, t, d, f3 = n2[k], n1[k], -d, -a2
        else:
            u, t, f3 = n1[k], n2[k], a1
        v = np.cross(d, u)
        v /= np.linalg.norm(v)
        w = np.cross(u, v)
        expected = [np.arctan2(w @ t, u @ t), v @ t, f3, np.linalg.norm(d)]
        assert f[k] == pytest.approx(expected, abs=1e-12)
