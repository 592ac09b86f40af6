"""Silhouette rendering: an exact vectorised scan-line rasteriser, and shaded pyrender images.

The rasteriser fills the union of all projected triangles (a pixel is set when its centre lies
in at least one triangle), whatever the mesh's winding or closedness. It never scans the
triangles themselves. Turned to one orientation in the image, the triangles form a 2-chain
whose winding number at a pixel is the number of triangles over it. That number is the winding
number of the chain's boundary: the edges whose two sides do not cancel, which are the
silhouette's outline and the folds of the surface. Those few edges are scan-converted with
signed crossings into a per-row difference array. So the cost follows the outline rather than
the face count, and overlapping triangles never cancel out the way an even-odd polygon fill does.
"""

from __future__ import annotations

import os
import weakref
from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import transform_points

NEAR_PLANE = 1e-4
SLIVER_AREA_PX2 = 1e-6


@dataclass(frozen=True)
class MeshEdges:
    """The undirected edges of a triangle list, and how each triangle side runs along its edge."""

    vertices: np.ndarray  # (E, 2) vertex indices, lower first
    of_side: np.ndarray  # (F, 3) edge of side k (vertex k to vertex k+1) of each face
    sense: np.ndarray  # (F, 3) +1 where that side runs from the lower vertex index to the higher

    @classmethod
    def of(cls, faces: np.ndarray) -> MeshEdges:
        """Edge table of an (F, 3) face array."""
        faces = np.asarray(faces, dtype=np.int64)
        a, b = faces, np.roll(faces, -1, axis=1)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        keys = lo * (int(faces.max(initial=0)) + 1) + hi
        _, first, inverse = np.unique(keys.ravel(), return_index=True, return_inverse=True)
        edges = np.column_stack([lo.ravel()[first], hi.ravel()[first]])
        return cls(edges, inverse.reshape(faces.shape), np.where(a < b, 1, -1))


# Edge tables by the identity of the face array they were made from. A weak reference checks
# that the array is still the one that was seen (ids are reused after garbage collection), and
# a copy of its contents that it was not edited in place since (a comparison costs 1-3 % of
# a render).
_EDGE_TABLES: dict[int, tuple[weakref.ref, np.ndarray, MeshEdges]] = {}


def mesh_edges(faces: np.ndarray) -> MeshEdges:
    """The edge table of a face array, built once per array (meshes are rendered many times)."""
    key = id(faces)
    entry = _EDGE_TABLES.get(key)
    if entry is not None and entry[0]() is faces and np.array_equal(entry[1], faces):
        return entry[2]
    table = MeshEdges.of(faces)
    _EDGE_TABLES[key] = (weakref.ref(faces, lambda _, k=key: _EDGE_TABLES.pop(k, None)), faces.copy(), table)
    return table


@dataclass(frozen=True)
class Silhouette:
    """A binary silhouette stored as its bounding box: rows [row, row + h), columns [col, col + w)
    of an image of `shape`. Verification compares thousands of trial silhouettes with one
    observed mask, and whole-frame masks would cost more than the rasterising itself."""

    shape: tuple[int, int]
    row: int
    col: int
    crop: np.ndarray  # (h, w) bool

    @classmethod
    def empty(cls, shape: tuple[int, int]) -> Silhouette:
        """The silhouette that covers no pixel."""
        return cls(shape, 0, 0, np.zeros((0, 0), bool))

    @property
    def area(self) -> int:
        """Number of pixels covered."""
        return int(np.count_nonzero(self.crop))

    def full(self) -> np.ndarray:
        """The whole (H, W) uint8 mask."""
        mask = np.zeros(self.shape, np.uint8)
        h, w = self.crop.shape
        mask[self.row : self.row + h, self.col : self.col + w] = self.crop
        return mask

    def touches_border(self) -> bool:
        """True when a covered pixel lies in the outermost rows or columns of the image."""
        if self.crop.size == 0:
            return False
        h, w = self.crop.shape
        H, W = self.shape
        return bool((self.row == 0 and self.crop[0].any()) or (self.row + h == H and self.crop[-1].any())
                    or (self.col == 0 and self.crop[:, 0].any()) or (self.col + w == W and self.crop[:, -1].any()))

    def iou(self, other: Silhouette | np.ndarray, other_area: int | None = None) -> float:
        """Intersection over union with another silhouette or a whole-image boolean mask (0 when
        both are empty); `other_area`, when known, saves counting the other's pixels."""
        if isinstance(other, Silhouette):
            r0, c0 = max(self.row, other.row), max(self.col, other.col)
            r1 = min(self.row + self.crop.shape[0], other.row + other.crop.shape[0])
            c1 = min(self.col + self.crop.shape[1], other.col + other.crop.shape[1])
            inter = 0 if r1 <= r0 or c1 <= c0 else int(np.count_nonzero(
                self.crop[r0 - self.row : r1 - self.row, c0 - self.col : c1 - self.col]
                & other.crop[r0 - other.row : r1 - other.row, c0 - other.col : c1 - other.col]))
            area = other.area if other_area is None else other_area
        else:
            h, w = self.crop.shape
            inter = int(np.count_nonzero(self.crop & other[self.row : self.row + h, self.col : self.col + w]))
            area = int(np.count_nonzero(other)) if other_area is None else other_area
        return inter / max(self.area + area - inter, 1)

    def moments(self) -> tuple[float, np.ndarray]:
        """Area (pixels) and centroid (u, v)."""
        if self.crop.size == 0:
            return 0.0, np.zeros(2)
        m = cv2.moments(self.crop.view(np.uint8), binaryImage=True)
        area = float(m["m00"])
        return area, np.array([m["m10"] + self.col * area, m["m01"] + self.row * area]) / max(area, 1.0)


def _scan_outline(u_ends: np.ndarray, v_ends: np.ndarray, w: np.ndarray, shape: tuple[int, int]) -> Silhouette:
    """Scan-convert the live edges of a chain (projected ends (L, 2) in u and v, integer weights
    (L,)) into the pixel centres of nonzero winding number, inside the edges' bounding box."""
    H, W = shape
    # Reductions over the short axis of an (L, 2) array are slow in numpy: the two columns are
    # compared instead.
    ua, ub, va, vb = u_ends[:, 0], u_ends[:, 1], v_ends[:, 0], v_ends[:, 1]
    y_lo, y_hi = np.minimum(va, vb), np.maximum(va, vb)
    r0 = max(int(np.ceil(y_lo.min())), 0)
    r1 = min(int(np.floor(y_hi.max())), H - 1)
    c0 = max(int(np.ceil(np.minimum(ua, ub).min())), 0)
    c1 = min(int(np.floor(np.maximum(ua, ub).max())), W - 1)
    if r1 < r0 or c1 < c0:
        return Silhouette.empty(shape)
    bh, bw = r1 - r0 + 1, c1 - c0 + 1
    # Half-open in y (rows y_lo <= y < y_hi): an outline vertex shared by two edges is crossed once.
    row_lo = np.maximum(np.ceil(y_lo) - r0, 0).astype(np.int64)
    row_hi = np.minimum(np.ceil(y_hi) - r0, bh).astype(np.int64)  # exclusive
    rows_per_edge = np.maximum(row_hi - row_lo, 0)
    total = int(rows_per_edge.sum())
    if total == 0:
        return Silhouette.empty(shape)
    edge_idx = np.repeat(np.arange(len(w)), rows_per_edge)
    starts = np.cumsum(rows_per_edge) - rows_per_edge
    rows = row_lo[edge_idx] + (np.arange(total) - starts[edge_idx])
    ua_, ub_ = ua[edge_idx] - c0, ub[edge_idx] - c0
    va_, vb_ = va[edge_idx] - r0, vb[edge_idx] - r0
    x = ua_ + (rows - va_) * (ub_ - ua_) / (vb_ - va_)
    # A crossing counts for the pixel centres at or to the right of it, signed by the edge's
    # direction in y; the cumulative sum along a row is then the winding number.
    col = np.clip(np.ceil(x), 0, bw).astype(np.int64)
    stride = bw + 1
    diff = np.bincount(rows * stride + col, w[edge_idx] * np.sign(vb_ - va_), minlength=bh * stride)
    coverage = np.cumsum(diff.reshape(bh, stride)[:, :bw], axis=1)
    return Silhouette(shape, r0, c0, np.abs(coverage) > 0.5)


def rasterize_silhouette(
    vertices_cam: np.ndarray, faces: np.ndarray, camera: CameraIntrinsics, closed: bool = False
) -> np.ndarray:
    """Binary silhouette (H, W) uint8 of a mesh whose vertices are given in the optical frame.

    For a `closed` mesh (watertight, faces wound outward) only the faces turned to the camera
    count: every ray that meets such a mesh enters through one, so the silhouette is the same.
    Faces with a vertex behind the near plane are left out. A pixel centre exactly on the
    outline counts on its left and top edges, not on its right and bottom ones, so a square
    from pixel 2.0 to 5.0 covers the 3 x 3 centres 2, 3 and 4.
    """
    return rasterize_silhouette_cropped(vertices_cam, faces, camera, closed).full()


def rasterize_silhouette_cropped(
    vertices_cam: np.ndarray, faces: np.ndarray, camera: CameraIntrinsics, closed: bool = False
) -> Silhouette:
    """`rasterize_silhouette` as a bounding-box `Silhouette`."""
    shape = (camera.height, camera.width)
    faces = faces if isinstance(faces, np.ndarray) else np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return Silhouette.empty(shape)
    edges = mesh_edges(faces)
    z = vertices_cam[:, 2]
    in_front = z > NEAR_PLANE
    zs = np.where(in_front, z, 1.0)
    u = camera.fx * vertices_cam[:, 0] / zs + camera.cx
    v = camera.fy * vertices_cam[:, 1] / zs + camera.cy
    # Orientation of each projected triangle: the sign of its signed area.
    ua, ub, uc = u[faces].T
    va, vb, vc = v[faces].T
    area = (ub - ua) * (vc - va) - (uc - ua) * (vb - va)
    # Slivers whose area is at the level of rounding could get the wrong sign and cancel a real
    # face's coverage; leaving them out of the chain is exact up to pixel centres on a line.
    area[np.abs(area) < SLIVER_AREA_PX2] = 0.0
    if closed:
        # A face turned to the camera winds counter-clockwise as the camera sees it, which is
        # negative area with the image's y axis down; the faces turned away are dropped.
        area = np.minimum(area, 0.0)
    orientation = np.sign(area) * in_front[faces].all(axis=1)
    # Every face turned to positive orientation: each side adds its sense along its edge, and
    # the sides shared by two faces cancel.
    weight = np.bincount(edges.of_side.ravel(), (edges.sense * orientation[:, None]).ravel(),
                         minlength=len(edges.vertices))
    live = np.nonzero(np.rint(weight))[0]
    if len(live) == 0:
        return Silhouette.empty(shape)
    ends = edges.vertices[live]
    return _scan_outline(u[ends], v[ends], np.rint(weight[live]), shape)


def render_model_silhouette(
    vertices: np.ndarray, faces: np.ndarray, T_cam_obj: np.ndarray, camera: CameraIntrinsics, closed: bool = False
) -> np.ndarray:
    """Silhouette of a mesh (vertices in its own frame) placed at T_cam_obj."""
    return rasterize_silhouette(transform_points(T_cam_obj, vertices), faces, camera, closed)


def silhouette_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two binary masks (0 when both are empty)."""
    return np.count_nonzero(a & b) / max(np.count_nonzero(a | b), 1)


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



def rasterize_depth(vertices_cam: np.ndarray, faces: np.ndarray, camera: CameraIntrinsics) -> np.ndarray:
    """Depth image (H, W) float32, metres along the optical axis, 0 where no face is hit.

    A z-buffer over pixel centres: each face covers the centres inside its projection (same
    half-open rule as `rasterize_silhouette`), and its depth there is the exact intersection of
    the pixel's ray with the face's plane, not an interpolation. Faces with a vertex behind the
    near plane are left out. Vectorised over faces and covered pixels.
    """
    H, W = camera.height, camera.width
    depth = np.full(H * W, np.inf)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return np.zeros((H, W), np.float32)
    P = np.asarray(vertices_cam, dtype=float)
    z = P[:, 2]
    zs = np.where(z > NEAR_PLANE, z, 1.0)
    u = camera.fx * P[:, 0] / zs + camera.cx
    v = camera.fy * P[:, 1] / zs + camera.cy
    keep = (z[faces] > NEAR_PLANE).all(axis=1)
    uf, vf = u[faces[keep]], v[faces[keep]]  # (F, 3)
    A, B, C = (P[faces[keep][:, i]] for i in range(3))
    normal = np.cross(B - A, C - A)
    offset = np.einsum("ij,ij->i", normal, A)
    c0 = np.clip(np.ceil(uf.min(axis=1)), 0, W).astype(np.int64)
    c1 = np.clip(np.ceil(uf.max(axis=1)), 0, W).astype(np.int64)  # exclusive
    r0 = np.clip(np.ceil(vf.min(axis=1)), 0, H).astype(np.int64)
    r1 = np.clip(np.ceil(vf.max(axis=1)), 0, H).astype(np.int64)
    bw, bh = np.maximum(c1 - c0, 0), np.maximum(r1 - r0, 0)
    counts = bw * bh
    live = np.nonzero(counts)[0]
    # Bound memory: faces are taken in chunks of about four million candidate pixels.
    chunk_of = np.cumsum(counts[live]) // 4_000_000
    for c in np.unique(chunk_of):
        chunk = live[chunk_of == c]
        n = counts[chunk]
        f = np.repeat(chunk, n)
        k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        col = c0[f] + k % bw[f]
        row = r0[f] + k // bw[f]
        # Edge functions at the pixel centre; inside when all three agree in sign.
        e = [(uf[f, (i + 1) % 3] - uf[f, i]) * (row - vf[f, i]) - (vf[f, (i + 1) % 3] - vf[f, i]) * (col - uf[f, i])
             for i in range(3)]
        inside = ((e[0] >= 0) & (e[1] >= 0) & (e[2] >= 0)) | ((e[0] <= 0) & (e[1] <= 0) & (e[2] <= 0))
        f, col, row = f[inside], col[inside], row[inside]
        ray = np.stack([(col - camera.cx) / camera.fx, (row - camera.cy) / camera.fy, np.ones(len(f))], axis=1)
        denom = np.einsum("ij,ij->i", normal[f], ray)
        with np.errstate(divide="ignore", invalid="ignore"):
            zz = offset[f] / denom
        ok = np.isfinite(zz) & (zz > NEAR_PLANE)
        np.minimum.at(depth, row[ok] * W + col[ok], zz[ok])
    depth[~np.isfinite(depth)] = 0.0
    return depth.reshape(H, W).astype(np.float32)


def render_model_depth(vertices: np.ndarray, faces: np.ndarray, T_cam_obj: np.ndarray,
                       camera: CameraIntrinsics) -> np.ndarray:
    """Depth image of a mesh (vertices in its own frame) placed at T_cam_obj."""
    return rasterize_depth(transform_points(T_cam_obj, vertices), faces, camera)
