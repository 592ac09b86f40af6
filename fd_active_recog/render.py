"""Silhouette rendering: an exact vectorised scan-line rasteriser, and shaded pyrender images.

The rasteriser fills the union of all projected triangles (a pixel is set when its centre lies
in at least one triangle), which is the object's silhouette whatever the mesh's winding or
closedness. Coverage is counted with a per-row difference array, so overlapping triangles never
cancel out the way an even-odd polygon fill does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .camera import CameraIntrinsics
from .geometry import transform_points

NEAR_PLANE = 1e-4


def rasterize_silhouette(
    vertices_cam: np.ndarray, faces: np.ndarray, camera: CameraIntrinsics, closed: bool = False
) -> np.ndarray:
    """Binary silhouette (H, W) uint8 of a mesh whose vertices are given in the optical frame.

    For a `closed` mesh (watertight, faces wound outward) only the faces turned to the camera
    are drawn: every ray that meets such a mesh enters through one, so the silhouette is the
    same at about half the cost.
    """
    H, W = camera.height, camera.width
    tri_cam = vertices_cam[faces]  # (F, 3, 3)
    keep = (tri_cam[:, :, 2] > NEAR_PLANE).all(axis=1)
    if closed:
        normal = np.cross(tri_cam[:, 1] - tri_cam[:, 0], tri_cam[:, 2] - tri_cam[:, 0])
        keep &= np.einsum("ij,ij->i", normal, tri_cam[:, 0]) < 0
    tri_cam = tri_cam[keep]
    if len(tri_cam) == 0:
        return np.zeros((H, W), np.uint8)
    z = tri_cam[:, :, 2]
    u = camera.fx * tri_cam[:, :, 0] / z + camera.cx
    v = camera.fy * tri_cam[:, :, 1] / z + camera.cy
    # Work inside the bounding box of the projection only: cost follows the object, not the image.
    r0 = max(int(np.ceil(v.min())), 0)
    r1 = min(int(np.floor(v.max())), H - 1)
    c0 = max(int(np.ceil(u.min())), 0)
    c1 = min(int(np.floor(u.max())), W - 1)
    mask = np.zeros((H, W), np.uint8)
    if r1 < r0 or c1 < c0:
        return mask
    bh, bw = r1 - r0 + 1, c1 - c0 + 1
    v = v - r0
    u = u - c0
    row_lo = np.maximum(np.ceil(v.min(axis=1)), 0).astype(np.int64)
    row_hi = np.minimum(np.floor(v.max(axis=1)), bh - 1).astype(np.int64)
    rows_per_tri = np.maximum(row_hi - row_lo + 1, 0)
    if rows_per_tri.sum() == 0:
        return mask
    tri_idx = np.repeat(np.arange(len(u)), rows_per_tri)
    starts = np.cumsum(rows_per_tri) - rows_per_tri
    rows = row_lo[tri_idx] + (np.arange(len(tri_idx)) - starts[tri_idx])
    y = rows.astype(np.float64)
    tu, tv = u[tri_idx], v[tri_idx]
    x_lo = np.full(len(y), np.inf)
    x_hi = np.full(len(y), -np.inf)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        ya, yb, xa, xb = tv[:, a], tv[:, b], tu[:, a], tu[:, b]
        lo, hi = np.minimum(ya, yb), np.maximum(ya, yb)
        crosses = (y >= lo) & (y <= hi) & (hi > lo)
        t = np.where(crosses, (y - ya) / np.where(hi > lo, yb - ya, 1.0), 0.0)
        x = xa + t * (xb - xa)
        x_lo = np.where(crosses, np.minimum(x_lo, x), x_lo)
        x_hi = np.where(crosses, np.maximum(x_hi, x), x_hi)
    col_lo = np.maximum(np.ceil(x_lo), 0)
    col_hi = np.minimum(np.floor(x_hi), bw - 1)
    keep = np.isfinite(x_lo) & (col_lo <= col_hi)
    rows, col_lo, col_hi = rows[keep], col_lo[keep].astype(np.int64), col_hi[keep].astype(np.int64)
    stride = bw + 1
    diff = np.bincount(rows * stride + col_lo, minlength=bh * stride)
    diff -= np.bincount(rows * stride + col_hi + 1, minlength=bh * stride)
    coverage = np.cumsum(diff.reshape(bh, stride)[:, :bw], axis=1)
    mask[r0 : r1 + 1, c0 : c1 + 1] = coverage > 0
    return mask


def render_model_silhouette(
    vertices: np.ndarray, faces: np.ndarray, T_cam_obj: np.ndarray, camera: CameraIntrinsics, closed: bool = False
) -> np.ndarray:
    """Silhouette of a mesh (vertices in its own frame) placed at T_cam_obj."""
    return rasterize_silhouette(transform_points(T_cam_obj, vertices), faces, camera, closed)


def ensure_gl_platform() -> None:
    """Pick a headless OpenGL platform for pyrender before it is imported (EGL, else OSMesa)."""
    if "PYOPENGL_PLATFORM" not in os.environ:
        os.environ["PYOPENGL_PLATFORM"] = "egl"


@dataclass
class ShadedView:
    """A rendered camera image with its ground truth."""

    rgb: np.ndarray  # (H, W, 3) uint8
    mask: np.ndarray  # (H, W) uint8, 1 on the object
    depth: np.ndarray  # (H, W) float32 metres, 0 where empty


# The OpenGL camera looks along -z with y up; the optical frame looks along +z with y down.
PYRENDER_OFFSET = (0.5, 1.0)
OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


_RENDERERS: dict[tuple[int, int], object] = {}


def _offscreen_renderer(width: int, height: int):
    # One GL context per image size for the whole process: EGL contexts that are created and
    # garbage-collected repeatedly invalidate each other's display.
    import pyrender

    key = (width, height)
    if key not in _RENDERERS:
        _RENDERERS[key] = pyrender.OffscreenRenderer(width, height)
    return _RENDERERS[key]


class ShadedRenderer:
    """pyrender off-screen renderer of one mesh with lights, for test images and the simulator."""

    def __init__(self, camera: CameraIntrinsics) -> None:
        ensure_gl_platform()
        import pyrender

        self._pyrender = pyrender
        self.camera = camera
        self._renderer = _offscreen_renderer(camera.width, camera.height)

    def render(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        T_cam_obj: np.ndarray,
        colour: tuple[float, float, float] = (0.8, 0.7, 0.5),
        background: tuple[float, float, float] = (0.2, 0.2, 0.25),
        light_intensity: float = 3.0,
    ) -> ShadedView:
        """Render the mesh at T_cam_obj with a head light and a key light."""
        import trimesh

        pyrender = self._pyrender
        scene = pyrender.Scene(bg_color=[*background, 1.0], ambient_light=[0.25, 0.25, 0.25])
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[*colour, 1.0], roughnessFactor=0.7)
        mesh = pyrender.Mesh.from_trimesh(trimesh.Trimesh(vertices, faces, process=False), material=material)
        scene.add(mesh, pose=np.eye(4))
        cam = self.camera
        # pyrender samples pixels half a pixel off the optical convention in x and one pixel
        # off in y (its image rows are flipped); measured against the exact rasteriser.
        gl_cam = pyrender.IntrinsicsCamera(
            cam.fx, cam.fy, cam.cx + PYRENDER_OFFSET[0], cam.cy + PYRENDER_OFFSET[1], znear=0.01, zfar=20.0
        )
        T_obj_cam = np.linalg.inv(T_cam_obj)
        cam_pose = T_obj_cam @ OPTICAL_TO_GL
        scene.add(gl_cam, pose=cam_pose)
        scene.add(pyrender.DirectionalLight(intensity=light_intensity), pose=cam_pose)
        key = np.eye(4)
        key[:3, :3] = T_obj_cam[:3, :3] @ np.array([[1, 0, 0], [0, 0.8, -0.6], [0, 0.6, 0.8]])
        scene.add(pyrender.DirectionalLight(intensity=light_intensity * 0.6), pose=key @ OPTICAL_TO_GL)
        rgb, depth = self._renderer.render(scene)
        return ShadedView(np.ascontiguousarray(rgb[:, :, :3]), (depth > 0).astype(np.uint8), depth)

