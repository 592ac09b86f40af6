"""The simulated cell: URDF kinematics, IK with limits and collisions, rendering and ground truth."""

import numpy as np
import pytest

from fd_active_recog.active.nbv import camera_pose
from fd_active_recog.geometry.camera import intrinsics_for_fov
from fd_active_recog.objects.models import load_mesh_model, resolve_mesh_path
from fd_active_recog.silhouette.contour import extract_contour
from fd_active_recog.sim.arm_driver_node import resting_pose
from fd_active_recog.sim.scene import READY, SimScene


@pytest.fixture(scope="module")
def scene():
    bunny = load_mesh_model(resolve_mesh_path("pybullet_data://bunny.obj"), scale=0.09)
    s = SimScene(bunny, resting_pose(bunny, np.random.default_rng(0)), intrinsics_for_fov(640, 480, 60))
    yield s
    s.close()


def test_dimensions_match_the_rx90(scene):
    T = scene.camera_pose(np.zeros(6))  # straight up: 0.42 + 0.45 + 0.45 + 0.085 above the base
    np.testing.assert_allclose(T[:3, 3], [-0.5, 0.0, 1.405], atol=1e-6)
    np.testing.assert_allclose(np.degrees(scene.upper), [160, 137.5, 142.5, 270, 120, 270], atol=1e-4)
    np.testing.assert_allclose(np.degrees(scene.lower), [-160, -137.5, -142.5, -270, -105, -270], atol=1e-4)
    scene.set_joints(READY)


def test_ik_reaches_a_reachable_view_and_refuses_an_unreachable_one(scene):
    centre = scene.T_world_centred[:3, 3]
    T = camera_pose(centre, np.array([0.0, 0.6, 0.8]), 0.45)
    q = scene.solve_ik(T)
    assert q is not None
    got = scene.camera_pose(q)
    assert np.linalg.norm(got[:3, 3] - T[:3, 3]) < 0.005
    assert np.all(q >= scene.lower - 1e-9) and np.all(q <= scene.upper + 1e-9)
    far = camera_pose(centre, np.array([1.0, 0.0, 0.05]), 0.45)  # the far side at table height
    assert scene.solve_ik(far) is None
    below = camera_pose(centre + [0, 0, -0.3], np.array([0.0, 0.0, -1.0]), 0.2)  # under the table
    assert scene.solve_ik(below) is None
    scene.set_joints(scene.q)


def test_rendering_gives_depth_and_a_true_mask_that_segmentation_matches(scene):
    centre = scene.T_world_centred[:3, 3]
    T = camera_pose(centre, np.array([0.0, 0.6, 0.8]), 0.45)
    q = scene.solve_ik(T)
    scene.q = q
    scene.set_joints(q)
    frame = scene.render(scene.camera_pose())
    assert frame.rgb.shape == (480, 640, 3) and frame.depth.dtype == np.float32
    on = frame.object_mask.astype(bool)
    assert on.sum() > 1000
    assert 0.3 < np.median(frame.depth[on]) < 0.6  # the object is about 0.45 m away
    contour = extract_contour(frame.rgb)
    seg = contour.mask.astype(bool)
    import cv2

    filled = np.zeros_like(frame.object_mask)
    cv2.fillPoly(filled, [np.round(contour.polygon).astype(np.int32)], 1)
    iou = (filled.astype(bool) & on).sum() / (filled.astype(bool) | on).sum()
    assert iou > 0.95 and seg.any()


def test_moves_are_checked_for_collisions_along_the_way(scene):
    centre = scene.T_world_centred[:3, 3]

    def low_view(azimuth_deg: float) -> np.ndarray:
        az, el = np.radians(azimuth_deg), np.radians(5.0)
        q = scene.solve_ik(camera_pose(centre, np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                                                         np.sin(el)]), 0.3))
        assert q is not None
        return q

    # Both ends are free, but the straight joint-space swing between them passes through a collision.
    a, b = low_view(-140), low_view(100)
    assert not scene.path_free(a, b)
    route = scene.plan_path(a, b)
    assert route is not None and len(route) == 3  # back by way of the ready pose
    np.testing.assert_array_equal(route[-1], b)
    legs = [a, *route]
    assert all(scene.path_free(p, q) for p, q in zip(legs[:-1], legs[1:], strict=True))
    near = low_view(-120)
    assert scene.path_free(a, near) and len(scene.plan_path(a, near)) == 1
    np.testing.assert_allclose(scene.camera_pose(), scene.camera_pose(scene.q))  # the arm is left as it was
