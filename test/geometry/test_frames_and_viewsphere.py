"""View sphere tessellation and camera frames."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fd_active_recog.errors import ConfigError
from fd_active_recog.geometry.frames import (
    invert_transform,
    look_at_rotation,
    make_transform,
    rot_z,
    rotation_between,
)
from fd_active_recog.geometry.viewsphere import make_view_sphere, view_sphere_for_count


@pytest.mark.parametrize("n,neigh", [(80, 3), (320, 3), (20, 3), (42, 6), (162, 6), (1280, 3)])
def test_presets_have_the_right_count_and_neighbours(n, neigh):
    vs = view_sphere_for_count(n)
    assert len(vs) == n
    np.testing.assert_allclose(np.linalg.norm(vs.directions, axis=1), 1.0)
    assert vs.neighbours.shape[1] == neigh
    for i, row in enumerate(vs.neighbours):
        for j in row[row >= 0]:
            assert i in vs.neighbours[j]


def test_bad_view_counts_are_refused():
    with pytest.raises(ConfigError, match="choose one of"):
        view_sphere_for_count(100)
    with pytest.raises(ConfigError):
        make_view_sphere(2, "edges")


def test_camera_frames_look_at_the_centre_in_optical_convention():
    vs = view_sphere_for_count(320)
    R = vs.camera_rotations()
    for Ri, d in zip(R, vs.directions, strict=False):
        np.testing.assert_allclose(Ri.T @ Ri, np.eye(3), atol=1e-12)
        assert np.linalg.det(Ri) == pytest.approx(1.0)
        np.testing.assert_allclose(Ri[:, 2], -d, atol=1e-12)  # z forward, towards the centre
        assert Ri[:, 1] @ np.array([0, 0, 1.0]) <= 1e-9  # y down: image up points to +z where possible


def test_look_at_handles_the_pole():
    R = look_at_rotation(np.array([0, 0, -1.0]))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=6, max_size=6))
def test_rotation_between_maps_a_to_b(v):
    a, b = np.array(v[:3]), np.array(v[3:])
    if np.linalg.norm(a) < 1e-3 or np.linalg.norm(b) < 1e-3:
        return
    R = rotation_between(a, b)
    np.testing.assert_allclose(R @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-9)


def test_rot_z_rotates_image_x_towards_y_and_inverse():
    np.testing.assert_allclose(rot_z(np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    T = make_transform(rot_z(0.3), [1, 2, 3])
    np.testing.assert_allclose(T @ invert_transform(T), np.eye(4), atol=1e-12)
