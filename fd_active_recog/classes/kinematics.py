"""Rig maths, vectorised with numpy: Blender bone frames, rotations, forward kinematics, skinning, IK.

Conventions are Blender's, since the MakeHuman rig and walk cycle come from it:

- A bone's rest frame (armature space) has its origin at the head and its y axis along
  head -> tail; x and z follow Blender's ``vec_roll_to_mat3`` (the minimal rotation taking +y
  to the bone's direction, with its convention at -y itself, then the roll about the bone),
  in float64 and exactly orthonormal.
- A pose gives each bone a *basis* ``T(location) R(rotation)`` in its own rest frame; the posed
  armature-space matrix is ``P_b = P_parent @ (A_parent^-1 A_b) @ basis_b`` with ``A`` the rest
  matrices (``P_root = A_root @ basis_root``): Blender's rule for bones that inherit rotation
  and use local location, which every bone of the MakeHuman rig does.
- Linear-blend skinning: ``v' = sum_b w_vb (P_b A_b^-1) v``.
- ``rotation_euler`` in Blender's default XYZ mode is ``Rz(c) Ry(b) Rx(a)``.
"""

from __future__ import annotations

import numpy as np

SAFE_THRESHOLD = 6.1e-3  # Blender: theta = 1 + y above this is computed directly
CRITICAL_THRESHOLD = 2.5e-4  # Blender: x-z distance below this is the true singularity


def normalise(v: np.ndarray, axis: int = -1) -> np.ndarray:
    """Unit vectors along `axis` (zero vectors stay zero)."""
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about unit axes (..., 3) by angles (...) in radians (Rodrigues)."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)[..., None, None]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)
    outer = axis[..., :, None] * axis[..., None, :]
    return np.cos(angle) * np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * outer


def rotvec_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from rotation vectors (..., 3) (axis times angle, radians)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1)
    axis = rotvec / np.where(angle > 0, angle, 1.0)[..., None]
    return axis_angle_matrix(axis, angle)


def euler_xyz_matrix(angles: np.ndarray) -> np.ndarray:
    """Blender's XYZ Euler rotation ``Rz(c) Ry(b) Rx(a)`` for angles (..., 3) = (a, b, c) radians."""
    angles = np.asarray(angles, dtype=np.float64)
    ca, cb, cc = np.cos(angles[..., 0]), np.cos(angles[..., 1]), np.cos(angles[..., 2])
    sa, sb, sc = np.sin(angles[..., 0]), np.sin(angles[..., 1]), np.sin(angles[..., 2])
    return np.stack(
        [
            np.stack([cb * cc, sa * sb * cc - ca * sc, ca * sb * cc + sa * sc], -1),
            np.stack([cb * sc, sa * sb * sc + ca * cc, ca * sb * sc - sa * cc], -1),
            np.stack([-sb, sa * cb, ca * cb], -1),
        ],
        -2,
    )


def bone_rest_rotations(heads: np.ndarray, tails: np.ndarray, rolls: np.ndarray) -> np.ndarray:
    """Rest rotations (B, 3, 3) of bones from heads, tails (B, 3) and rolls (B,): Blender's vec_roll_to_mat3."""
    nor = normalise(np.asarray(tails, np.float64) - np.asarray(heads, np.float64))
    x, y, z = nor[:, 0], nor[:, 1], nor[:, 2]
    theta_alt = x * x + z * z
    regular = (1.0 + y > SAFE_THRESHOLD) | (theta_alt > CRITICAL_THRESHOLD**2)
    # theta = 1 + y, evaluated as (x^2 + z^2) / (1 - y) below the x-z plane so that it stays exact
    # near -y, where Blender (in float32) uses a Taylor expansion of the same quantity.
    theta = np.where(y < 0.0, theta_alt / np.maximum(1.0 - y, 1.0), 1.0 + y)
    theta = np.where(regular, theta, 1.0)
    b = np.empty((len(nor), 3, 3))
    b[:, 0, 0] = 1.0 - x * x / theta
    b[:, 1, 0] = -x
    b[:, 2, 0] = -x * z / theta
    b[:, 0, 1] = x
    b[:, 1, 1] = y
    b[:, 2, 1] = z
    b[:, 0, 2] = -x * z / theta
    b[:, 1, 2] = -z
    b[:, 2, 2] = 1.0 - z * z / theta
    b[~regular] = np.diag([-1.0, -1.0, 1.0])
    return axis_angle_matrix(nor, np.asarray(rolls, np.float64)) @ b


def rigid(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """4x4 rigid transforms (..., 4, 4) from rotations (..., 3, 3) and translations (..., 3)."""
    out = np.zeros(rotation.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def rigid_inverse(m: np.ndarray) -> np.ndarray:
    """Inverse of rigid 4x4 transforms (..., 4, 4)."""
    rt = np.swapaxes(m[..., :3, :3], -1, -2)
    return rigid(rt, -np.einsum("...ij,...j->...i", rt, m[..., :3, 3]))


def depth_levels(parents: np.ndarray) -> list[np.ndarray]:
    """Bone indices grouped by depth in the tree (roots first); `parents` holds -1 for roots."""
    depth = np.zeros(len(parents), dtype=np.int64)
    for b, p in enumerate(parents):
        d, q = 0, p
        while q >= 0:
            d, q = d + 1, parents[q]
        depth[b] = d
    return [np.flatnonzero(depth == d) for d in range(depth.max() + 1)]


def forward_kinematics(
    parents: np.ndarray,
    levels: list[np.ndarray],
    rest: np.ndarray,
    basis: np.ndarray,
    world_rotations: dict[int, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Posed armature-space matrices (B, 4, 4) down the parent chain, one batched product per depth.

    `rest` are the rest matrices A (B, 4, 4), `basis` the pose bases (B, 4, 4). For a bone in
    `world_rotations` its basis rotation is replaced by the one giving that armature-space
    rotation (Blender's Copy Rotation in world space, or an IK result). Returns the posed
    matrices and the bases actually used.
    """
    basis = basis.copy()
    relative = rest.copy()
    child = parents >= 0
    relative[child] = rigid_inverse(rest[parents[child]]) @ rest[child]
    posed = np.empty_like(rest)
    overrides = world_rotations or {}
    for level in levels:
        parent = parents[level]
        frame = np.where((parent >= 0)[:, None, None], posed[np.maximum(parent, 0)] @ relative[level], rest[level])
        for i, b in enumerate(level):
            if b in overrides:
                # R_frame @ R_basis = R_wanted
                basis[b, :3, :3] = frame[i, :3, :3].T @ overrides[b]
        posed[level] = frame @ basis[level]
    return posed, basis


def skin_vertices(
    vertices: np.ndarray, bone_index: np.ndarray, bone_weight: np.ndarray, skin: np.ndarray
) -> np.ndarray:
    """Linear-blend skinning of (V, 3) vertices by per-vertex bones (V, K), weights (V, K), skin matrices (B, 4, 4)."""
    from .skin_kernel import skin as compiled

    V, K = np.shape(bone_index)
    if np.shape(vertices) != (V, 3) or np.shape(bone_weight) != (V, K) or np.ndim(skin) != 3 \
            or np.shape(skin)[1:] != (4, 4):
        raise ValueError(f"skinning needs (V, 3) vertices, (V, K) bones and weights and (B, 4, 4) matrices, got "
                         f"{np.shape(vertices)}, {np.shape(bone_index)}, {np.shape(bone_weight)}, {np.shape(skin)}")
    if V and K and (np.min(bone_index) < 0 or np.max(bone_index) >= len(skin)):
        raise ValueError(f"bone indices must lie in [0, {len(skin)}): the compiled loop reads them unchecked")
    return compiled(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(bone_index, dtype=np.int64),
                    np.ascontiguousarray(bone_weight, dtype=np.float64), np.ascontiguousarray(skin, dtype=np.float64))


def frame_rotation(u0: np.ndarray, n0: np.ndarray, u1: np.ndarray, n1: np.ndarray) -> np.ndarray:
    """The rotation taking direction u0 to u1 and the plane normal n0 (made orthogonal to u0) to n1."""

    def frame(u: np.ndarray, n: np.ndarray) -> np.ndarray:
        u = normalise(u)
        n = normalise(n - np.dot(n, u) * u)
        return np.stack([u, n, np.cross(u, n)], axis=1)

    return frame(u1, n1) @ frame(u0, n0).T


def two_bone_ik(
    root: np.ndarray, target: np.ndarray, pole: np.ndarray, upper: float, lower: float
) -> tuple[np.ndarray, np.ndarray]:
    """Middle joint and end of a two-segment chain from `root` reaching for `target`, bending towards `pole`.

    The chain is stretched (or folded) as far as it can when the target is out of reach; the
    middle joint lies in the plane of root, target and pole, on the pole's side.
    """
    reach = target - root
    distance = float(np.linalg.norm(reach))
    axis = reach / distance if distance > 1e-12 else np.array([0.0, 0.0, -1.0])
    distance = float(np.clip(distance, abs(upper - lower) + 1e-9, upper + lower - 1e-9))
    along = (upper**2 - lower**2 + distance**2) / (2.0 * distance)
    across = np.sqrt(max(upper**2 - along**2, 0.0))
    side = pole - root
    side = side - np.dot(side, axis) * axis
    norm = np.linalg.norm(side)
    if norm < 1e-12:
        side = np.cross(axis, [1.0, 0.0, 0.0])
        norm = np.linalg.norm(side)
    return root + along * axis + across * side / norm, root + distance * axis
