"""Rigid-body frames and rotations. Convention: T_a_b maps points in frame b into frame a."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

WORLD_UP = np.array([0.0, 0.0, 1.0])


def look_at_rotation(forward: np.ndarray, up: np.ndarray = WORLD_UP) -> np.ndarray:
    """Rotation R_ref_cam of an optical frame (z forward, x right, y down) looking along `forward`.

    `forward` may be (3,) or (n, 3); image "up" (-y) is as close to `up` as possible. When
    `forward` is parallel to `up`, the reference y axis serves as up instead.
    """
    f = np.atleast_2d(np.asarray(forward, dtype=float))
    z = f / np.linalg.norm(f, axis=1, keepdims=True)
    up = np.broadcast_to(np.asarray(up, dtype=float), z.shape).copy()
    degenerate = np.abs(np.einsum("ij,ij->i", z, up / np.linalg.norm(up, axis=1, keepdims=True))) > 0.999
    up[degenerate] = [0.0, 1.0, 0.0]
    x = np.cross(z, up)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=2)
    return R[0] if np.ndim(forward) == 1 else R


def rot_z(phi: np.ndarray | float) -> np.ndarray:
    """Rotation about the optical axis by `phi` (radians), i.e. image rotation from x towards y."""
    phi = np.asarray(phi, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    R = np.zeros(phi.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vector(s) `a` onto `b` (Rodrigues), shapes (3,) or (n, 3)."""
    if np.ndim(a) == 1 and np.ndim(b) == 1:
        # One pair (the common case per image): R = I + [v]x + [v]x^2 / (1 + cos), no trigonometry.
        # Plain floats: for three components numpy's per-call overhead is most of the cost.
        ax, ay, az = (float(v) for v in np.asarray(a, dtype=float))
        bx, by, bz = (float(v) for v in np.asarray(b, dtype=float))
        na, nb = math.sqrt(ax * ax + ay * ay + az * az), math.sqrt(bx * bx + by * by + bz * bz)
        ax, ay, az, bx, by, bz = ax / na, ay / na, az / na, bx / nb, by / nb, bz / nb
        c = ax * bx + ay * by + az * bz
        if c > -0.999:
            x, y, z = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
            k = 1.0 / (1.0 + c)
            return np.array([
                [1.0 - (y * y + z * z) * k, -z + x * y * k, y + x * z * k],
                [z + x * y * k, 1.0 - (x * x + z * z) * k, -x + y * z * k],
                [-y + x * z * k, x + y * z * k, 1.0 - (x * x + y * y) * k],
            ])
    a2 = np.atleast_2d(np.asarray(a, dtype=float))
    b2 = np.atleast_2d(np.asarray(b, dtype=float))
    a2 = a2 / np.linalg.norm(a2, axis=1, keepdims=True)
    b2 = b2 / np.linalg.norm(b2, axis=1, keepdims=True)
    a2, b2 = np.broadcast_arrays(a2, b2)
    v = np.cross(a2, b2)
    sin = np.linalg.norm(v, axis=1)
    cos = np.einsum("ij,ij->i", a2, b2)
    # Axis-angle form, well conditioned up to (but excluding) exactly opposite vectors.
    axis = np.zeros_like(v)
    ok = sin > 1e-12
    axis[ok] = v[ok] / sin[ok, None]
    opposite = ~ok & (cos < 0)
    for i in np.nonzero(opposite)[0]:
        ortho = np.cross(a2[i], [1.0, 0.0, 0.0])
        if np.linalg.norm(ortho) < 1e-6:
            ortho = np.cross(a2[i], [0.0, 1.0, 0.0])
        axis[i] = ortho / np.linalg.norm(ortho)
    angle = np.arctan2(sin, cos)
    angle[~ok & ~opposite] = 0.0
    angle[opposite] = np.pi
    K = np.zeros((len(v), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    K = K - np.transpose(K, (0, 2, 1))
    R = np.eye(3) + np.sin(angle)[:, None, None] * K + (1.0 - np.cos(angle))[:, None, None] * (K @ K)
    return R[0] if np.ndim(a) == 1 and np.ndim(b) == 1 else R


def rotations_from_z(rays: np.ndarray) -> np.ndarray:
    """rotation_between(z, r) for many unit rays r (n, 3) at once: the optical axis turned onto each.

    With a = z the cross product is (-r_y, r_x, 0) and R = I + K + K^2 / (1 + r_z); rays must not
    point backwards (r_z > -1), which holds for anything a camera sees.
    """
    r = np.asarray(rays, dtype=float)
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    k = 1.0 / (1.0 + z)
    R = np.empty((len(r), 3, 3))
    R[:, 0, 0] = 1.0 - x * x * k
    R[:, 0, 1] = -x * y * k
    R[:, 0, 2] = x
    R[:, 1, 0] = -x * y * k
    R[:, 1, 1] = 1.0 - y * y * k
    R[:, 1, 2] = y
    R[:, 2, 0] = -x
    R[:, 2, 1] = -y
    R[:, 2, 2] = z
    return R


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform from a rotation and a translation."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Geodesic angle between two rotations, in degrees."""
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (n, 3) points."""
    return points @ T[:3, :3].T + T[:3, 3]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniformly distributed random rotation matrix."""
    return Rotation.random(random_state=rng).as_matrix()


def poses_close(a: np.ndarray, b: np.ndarray, max_translation: float, max_rotation_deg: float) -> bool:
    """True when two 4x4 poses differ by less than both limits (a camera standing still)."""
    cos = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return bool(np.linalg.norm(a[:3, 3] - b[:3, 3]) < max_translation
                and np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) < max_rotation_deg)


# An object has two frames: its own (the mesh file's, after scale and up-axis) and the centred
# one (the same axes with the origin at the model centre, `centre` in own coordinates), so
# T_x_obj = T_x_centred @ T(-centre). These two are the only place that conversion is written.
def own_from_centred(T_x_centred: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """T_x_obj of the object's own frame from the pose of its centred frame; shapes (..., 4, 4), (..., 3)."""
    T = np.array(T_x_centred, dtype=float, copy=True)
    T[..., :3, 3] -= np.einsum("...ij,...j->...i", T[..., :3, :3], np.asarray(centre, dtype=float))
    return T


def centred_from_own(T_x_obj: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """T_x_centred of the centred frame from the pose of the object's own frame (inverse of the above)."""
    T = np.array(T_x_obj, dtype=float, copy=True)
    T[..., :3, 3] += np.einsum("...ij,...j->...i", T[..., :3, :3], np.asarray(centre, dtype=float))
    return T


def project_to_rotation(M: np.ndarray) -> np.ndarray:
    """Nearest rotation(s) to 3x3 matrices M (..., 3, 3) in the Frobenius norm."""
    U, _, Vt = np.linalg.svd(M)
    R = U @ Vt
    flip = np.linalg.det(R) < 0
    if np.any(flip):
        U = U.copy()
        U[..., :, 2] *= np.where(flip, -1.0, 1.0)[..., None]
        R = U @ Vt
    return R


def chordal_mean(rotations: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted chordal L2 mean of rotation matrices: the weighted sum projected onto SO(3)."""
    return project_to_rotation(np.einsum("n,nij->ij", weights, rotations))


def twist(M: np.ndarray) -> np.ndarray:
    """Rotation angle about the optical axis of rotation matrices (..., 3, 3)."""
    return np.arctan2(M[..., 1, 0] - M[..., 0, 1], M[..., 0, 0] + M[..., 1, 1])
