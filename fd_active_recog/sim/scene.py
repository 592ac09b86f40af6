"""pybullet world: a table, an RX90-like arm with a camera at its flange, one known object.

Inverse kinematics is pybullet's default solver (IK_SDLS segfaults on this machine), seeded from
a bent ready pose with joint 1 aimed at the target's azimuth; every solution is checked by
forward kinematics, joint limits, self-collision and contact with the table and the object,
and so is every joint-space move to it, along the way. Images come from pybullet's
TinyRenderer, which also gives ground-truth segmentation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import invert_transform, make_transform
from ..objects.models import ObjectModel
from ..paths import installed_file

URDF = installed_file("sim", "urdf/rx90.urdf")
OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
READY = np.radians([0.0, 35.0, 70.0, 0.0, 60.0, 0.0])  # bent, camera looking down and forward


@dataclass
class Frame:
    """One rendered camera frame with its ground truth."""

    rgb: np.ndarray
    depth: np.ndarray  # metres, float32
    object_mask: np.ndarray  # uint8
    T_world_cam: np.ndarray


class SimScene:
    """The simulated cell. World frame: table top at z = 0, object near the origin."""

    def __init__(self, model: ObjectModel, T_world_centred: np.ndarray, camera: CameraIntrinsics,
                 base_xy: tuple[float, float] = (-0.5, 0.0), noise_sigma: float = 2.0,
                 rng: np.random.Generator | None = None) -> None:
        self.client = p.connect(p.DIRECT)
        self.camera = camera
        self.noise_sigma = noise_sigma
        self.rng = rng or np.random.default_rng(0)
        self.model = model
        self.T_world_centred = T_world_centred
        c = self.client
        table = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.8, 0.8, 0.02], physicsClientId=c)
        table_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.8, 0.8, 0.02], rgbaColor=[0.35, 0.36, 0.4, 1],
                                        physicsClientId=c)
        self.table = p.createMultiBody(0, table, table_vis, basePosition=[0.1, 0, -0.02], physicsClientId=c)
        self.arm = p.loadURDF(str(URDF), basePosition=[base_xy[0], base_xy[1], 0.0], useFixedBase=True,
                              physicsClientId=c)
        self.joints = [i for i in range(p.getNumJoints(self.arm, physicsClientId=c))
                       if p.getJointInfo(self.arm, i, physicsClientId=c)[2] == p.JOINT_REVOLUTE]
        self.camera_link = p.getNumJoints(self.arm, physicsClientId=c) - 1
        info = [p.getJointInfo(self.arm, i, physicsClientId=c) for i in self.joints]
        self.lower = np.array([j[8] for j in info])
        self.upper = np.array([j[9] for j in info])
        verts = model.vertices.astype(float).tolist()
        faces = model.faces.reshape(-1).astype(int).tolist()
        vis = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=faces, rgbaColor=[0.85, 0.75, 0.55, 1],
                                  physicsClientId=c)
        col = p.createCollisionShape(p.GEOM_MESH, vertices=verts, indices=faces, physicsClientId=c)
        pos = T_world_centred[:3, 3]
        from scipy.spatial.transform import Rotation

        quat = Rotation.from_matrix(T_world_centred[:3, :3]).as_quat()
        self.object = p.createMultiBody(0, col, vis, basePosition=pos.tolist(), baseOrientation=quat.tolist(),
                                        physicsClientId=c)
        self.q = READY.copy()
        self.set_joints(self.q)

    # -- kinematics ---------------------------------------------------------------------------
    def set_joints(self, q: np.ndarray) -> None:
        """Put the arm at joint angles q (radians)."""
        for j, v in zip(self.joints, q, strict=True):
            p.resetJointState(self.arm, j, float(v), physicsClientId=self.client)

    def camera_pose(self, q: np.ndarray | None = None) -> np.ndarray:
        """T_world_cam of the optical frame at joints q (default: the current ones)."""
        if q is not None:
            self.set_joints(q)
        s = p.getLinkState(self.arm, self.camera_link, computeForwardKinematics=True, physicsClientId=self.client)
        from scipy.spatial.transform import Rotation

        return make_transform(Rotation.from_quat(s[5]).as_matrix(), np.array(s[4]))

    def in_collision(self) -> bool:
        """Self-collision (non-adjacent links) or contact with the table or the object."""
        c = self.client
        p.performCollisionDetection(physicsClientId=c)
        for other in (self.table, self.object):
            if p.getClosestPoints(self.arm, other, 0.005, physicsClientId=c):
                contacts = p.getClosestPoints(self.arm, other, 0.005, physicsClientId=c)
                if any(cp[3] > 0 for cp in contacts):  # the base may stand on the table
                    return True
        n = len(self.joints) + 1
        for a in range(-1, n):
            for b in range(a + 2, n):
                if p.getClosestPoints(self.arm, self.arm, 0.0, linkIndexA=a, linkIndexB=b, physicsClientId=c):
                    return True
        return False

    def path_free(self, q_from: np.ndarray, q_to: np.ndarray, step_deg: float = 3.0) -> bool:
        """True when the straight joint-space move from q_from to q_to collides nowhere (checked
        at least every `step_deg` of the joint that moves most)."""
        delta = np.asarray(q_to, float) - np.asarray(q_from, float)
        n = max(1, int(np.ceil(np.degrees(np.abs(delta).max()) / step_deg)))
        try:
            for i in range(1, n):
                self.set_joints(q_from + (i / n) * delta)
                if self.in_collision():
                    return False
            return True
        finally:
            self.set_joints(self.q)

    def plan_path(self, q_from: np.ndarray, q_to: np.ndarray) -> list[np.ndarray] | None:
        """Collision-free joint waypoints ending at q_to: the straight move when it is free, else a
        retreat to the ready pose, a turn of the base joint there, and the approach; None if
        neither is free."""
        if self.path_free(q_from, q_to):
            return [np.asarray(q_to, float)]
        lift, turn = READY.copy(), READY.copy()
        lift[0], turn[0] = q_from[0], q_to[0]
        route = [np.asarray(q_from, float), lift, turn, np.asarray(q_to, float)]
        if all(self.path_free(a, b) for a, b in zip(route[:-1], route[1:], strict=True)):
            return route[1:]
        return None

    def solve_ik(self, T_world_cam: np.ndarray, tol_pos: float = 0.005, tol_deg: float = 2.0) -> np.ndarray | None:
        """Joint angles that put the camera at T_world_cam, or None (out of reach, limits, collision)."""
        from scipy.spatial.transform import Rotation

        target = T_world_cam[:3, 3]
        quat = Rotation.from_matrix(T_world_cam[:3, :3]).as_quat()
        base = np.array(p.getBasePositionAndOrientation(self.arm, physicsClientId=self.client)[0])
        seed = READY.copy()
        seed[0] = np.arctan2(target[1] - base[1], target[0] - base[0])
        best = None
        for attempt in range(3):
            self.set_joints(seed if attempt == 0 else self.q)
            q = np.array(p.calculateInverseKinematics(
                self.arm, self.camera_link, target.tolist(), quat.tolist(),
                lowerLimits=self.lower.tolist(), upperLimits=self.upper.tolist(),
                jointRanges=(self.upper - self.lower).tolist(), restPoses=seed.tolist(),
                maxNumIterations=300, residualThreshold=1e-5, physicsClientId=self.client))
            # Joints 4 and 6 turn 540 degrees: wrap into range before judging the limits.
            for j in (3, 5):
                while q[j] > self.upper[j]:
                    q[j] -= 2 * np.pi
                while q[j] < self.lower[j]:
                    q[j] += 2 * np.pi
            if np.any(q < self.lower - 1e-6) or np.any(q > self.upper + 1e-6):
                continue
            T = self.camera_pose(q)
            err_p = np.linalg.norm(T[:3, 3] - target)
            err_r = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3].T @ T_world_cam[:3, :3]) - 1) / 2, -1, 1)))
            if err_p < tol_pos and err_r < tol_deg and not self.in_collision():
                best = q
                break
        self.set_joints(self.q)
        return best

    # -- rendering ----------------------------------------------------------------------------
    def render(self, T_world_cam: np.ndarray) -> Frame:
        """Camera image (with sensor noise), depth and the object's true mask from a pose."""
        cam = self.camera
        near, far = 0.05, 5.0
        fov_y = np.degrees(2 * np.arctan(cam.height / (2 * cam.fy)))
        proj = p.computeProjectionMatrixFOV(fov_y, cam.width / cam.height, near, far)
        view = (OPTICAL_TO_GL @ invert_transform(T_world_cam)).T.ravel().tolist()
        _, _, rgba, depth_buf, seg = p.getCameraImage(
            cam.width, cam.height, view, proj, renderer=p.ER_TINY_RENDERER, lightDirection=[0.4, -0.3, 1.0],
            shadow=0, physicsClientId=self.client)
        rgb = np.asarray(rgba, np.uint8).reshape(cam.height, cam.width, 4)[:, :, :3].astype(np.float32)
        if self.noise_sigma > 0:
            rgb += self.rng.normal(0, self.noise_sigma, rgb.shape).astype(np.float32)
        zb = np.asarray(depth_buf, np.float32).reshape(cam.height, cam.width)
        depth = far * near / (far - (far - near) * zb)
        seg = np.asarray(seg).reshape(cam.height, cam.width)
        mask = ((seg & ((1 << 24) - 1)) == self.object).astype(np.uint8)
        depth[seg < 0] = 0.0
        return Frame(np.clip(rgb, 0, 255).astype(np.uint8), depth.astype(np.float32), mask, T_world_cam)

    def close(self) -> None:
        """Disconnect pybullet."""
        p.disconnect(self.client)
