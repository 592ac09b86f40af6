"""A mesh prepared once for fast silhouette renders: the cost of a render follows the outline.

`render.rasterize_silhouette` projects every vertex and computes every face's projected area
before it finds the chain's live edges. Whether a face is turned to the camera does not need
the projection: its projected signed area has the sign of det(A, B, C) = n . A in the camera
frame, with n = (B - A) x (C - A), which in the mesh's own frame is n . A - n . c for the
camera centre c. So a render evaluates one plane equation per face, finds the live edges (the
outline and the folds) from the faces on either side, and scans them in `outline_kernel`,
compiled: the folds of a rough scan make thousands of live edges, too many small steps for
numpy's whole-array operations.
Vertices are welded first: a triangle soup (an STL file) would otherwise make every side of
every face a live edge.

Renders agree with `rasterize_silhouette` pixel for pixel (tests check it) except at pixel
centres on an edge-on face. A pose that puts a vertex behind the near plane takes the general
rasteriser, which drops such faces.

The live edges of a rough scan are mostly folds inside the outline, a third of all edges on the
benchmark's noisy meshes, so even a compiled render costs in proportion to the face count. Pose
searches therefore run on `search_mesh`, a decimated copy whose silhouettes were checked against
the full mesh's, and the overlaps that decide anything are rendered from the full mesh.

A deforming mesh of fixed topology (method C's posed bodies) is prepared once and `moved`: its
edge tables stay, only the face planes are recomputed (0.1 ms for a 27k-face body, against 20 ms
for `of`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import look_at_rotation, make_transform
from ..geometry.viewsphere import make_view_sphere
from .outline_kernel import face_planes, render_outline
from .render import NEAR_PLANE, MeshEdges, Silhouette, rasterize_silhouette_cropped

# A face whose plane passes within this fraction of the scene's size of the camera centre is
# seen edge-on; its sign is rounding, and it takes no part in the chain.
EDGE_ON = 1e-12

# A mesh of more faces than this gets a decimated copy for pose searches (`search_mesh`), tried at
# each of SEARCH_COPY_FACES in turn. A copy is taken when its silhouettes overlap the full mesh's
# by at least SEARCH_COPY_MIN_IOU from each of the 20 directions of an icosahedron's faces, the
# bounding sphere 200 pixels in radius (the overlap of two outlines a fixed distance apart hardly
# depends on the scale, and a large one makes pixel rounding small).
SEARCH_COPY_MIN_FACES = 8000
SEARCH_COPY_FACES = (2000, 4000, 8000, 16000)
SEARCH_COPY_MIN_IOU = 0.98
# The decimator's aggressiveness (fast-simplification's `agg`, 0-10): 3 kept the outline better
# than its default 7 on rough scans.
SEARCH_COPY_AGGRESSIVENESS = 3


@dataclass(frozen=True)
class SilhouetteMesh:
    """Welded vertices, face planes and edge incidences of one mesh, for `render`."""

    vertices: np.ndarray  # (V, 3) welded, in the mesh's frame
    faces: np.ndarray  # (F, 3) into `vertices`, degenerate faces dropped
    closed: bool  # watertight with outward faces: front faces alone make the silhouette
    normals: np.ndarray  # (F, 3) (B - A) x (C - A), not normalised
    offsets: np.ndarray  # (F,) normal . A
    radius: float  # bounding sphere about the frame's origin
    pair_ends: np.ndarray  # (P, 2) vertex indices of the edges that two faces share
    pair_faces: np.ndarray  # (P, 2) those two faces
    pair_sense: np.ndarray  # (P, 2) +1 where the face's side runs from the first end to the second
    other_ends: np.ndarray  # (Q, 2) border and non-manifold edges
    other_edge: np.ndarray  # (I,) incidences on those edges: which edge (index into other_ends) ...
    other_face: np.ndarray  # (I,) ... which face ...
    other_sense: np.ndarray  # (I,) ... and its sense
    source: np.ndarray | None = None  # (V,) the input vertex each vertex was taken from; None: not movable

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray, closed: bool | None = None,
           weld: bool = True) -> SilhouetteMesh:
        """Weld exact duplicate vertices (unless `weld` is false), drop degenerate faces, and index the edges.

        `closed` None decides from the welded mesh: every edge shared by two faces running it in
        opposite directions, and a positive volume. An articulated mesh that will be `moved` is
        not welded: two parts that touch in one pose come apart in another.
        """
        vertices = np.array(vertices, dtype=np.float64, order="C")  # a copy: the caller's array may change
        if weld:
            unique, source, inverse = np.unique(vertices, axis=0, return_index=True, return_inverse=True)
        else:
            unique, source, inverse = vertices, np.arange(len(vertices)), np.arange(len(vertices))
        if len(unique) < len(vertices):
            source = None  # welding merged vertices: moving them apart later would be silently wrong
        welded = inverse.reshape(-1)[np.asarray(faces, dtype=np.int64)]
        a, b, c = welded.T
        welded = welded[(a != b) & (b != c) & (c != a)]
        edges = MeshEdges.of(welded)
        incidences = np.bincount(edges.of_side.ravel(), minlength=len(edges.vertices))
        net = np.bincount(edges.of_side.ravel(), edges.sense.ravel(), minlength=len(edges.vertices))
        normals, offsets = face_planes(np.ascontiguousarray(unique), np.ascontiguousarray(welded, dtype=np.int64))
        if closed is None:
            volume = offsets.sum() / 6.0  # sum of det(A, B, C) / 6 over the faces
            closed = bool(len(welded) and (incidences == 2).all() and (net == 0).all() and volume > 0)
        pair = incidences == 2
        face_of = np.repeat(np.arange(len(welded)), 3)
        side_edge = edges.of_side.ravel()
        order = np.argsort(side_edge, kind="stable")
        first = np.cumsum(incidences) - incidences  # where each edge's incidences start in `order`
        pair_idx = np.nonzero(pair)[0]
        slots = order[first[pair_idx][:, None] + np.arange(2)]  # (P, 2) positions in the side arrays
        other_idx = np.nonzero(~pair)[0]
        renumber = np.full(len(edges.vertices), -1)
        renumber[other_idx] = np.arange(len(other_idx))
        on_other = renumber[side_edge] >= 0
        index = np.int32 if max(len(unique), len(welded)) < 2**31 else np.int64  # halves the tables
        return cls(
            unique, welded, closed, normals, offsets, float(np.linalg.norm(unique, axis=1).max(initial=0.0)),
            edges.vertices[pair_idx].astype(index), face_of[slots].astype(index),
            edges.sense.ravel()[slots].astype(np.int8), edges.vertices[other_idx].astype(index),
            renumber[side_edge[on_other]], face_of[on_other].astype(index),
            edges.sense.ravel()[on_other].astype(np.int8), source,
        )

    def moved(self, vertices: np.ndarray) -> SilhouetteMesh:
        """The same surface with its input vertices (in the order given to `of`) moved: a posed body.

        The welding and the edge tables are kept, so vertices that were apart at `of` stay two
        vertices; the face planes and the bounding sphere are recomputed.
        """
        if self.source is None:
            raise ValueError("this SilhouetteMesh cannot be moved: it was not built by SilhouetteMesh.of, or "
                             "welding merged vertices (build it with weld=False)")
        vertices = np.asarray(vertices, dtype=np.float64)
        if vertices.shape != (len(self.source), 3):
            raise ValueError(f"moved() needs the {len(self.source)} input vertices, got shape {vertices.shape}")
        V = np.ascontiguousarray(vertices[self.source])
        normals, offsets = face_planes(V, np.ascontiguousarray(self.faces, dtype=np.int64))
        return replace(self, vertices=V, normals=normals, offsets=offsets,
                       radius=float(np.sqrt(np.einsum("ij,ij->i", V, V).max(initial=0.0))))

    @cached_property
    def search_mesh(self) -> SilhouetteMesh:
        """A copy with fewer faces whose silhouettes pass the check above, else this mesh itself."""
        if len(self.faces) <= SEARCH_COPY_MIN_FACES or self.radius == 0:
            return self
        import fast_simplification

        probe = CameraIntrinsics(512, 512, 800.0, 800.0, 255.5, 255.5)  # the sphere 200 px at 4 radii
        rotations = look_at_rotation(-make_view_sphere(0).directions)
        poses = [make_transform(R.T, [0.0, 0.0, 4.0 * self.radius]) for R in rotations]
        full = [self.render(T, probe) for T in poses]
        copy = self
        # From the most faces down, each copy decimated from the one before (so that an 80k mesh
        # is decimated once), and checked against the full mesh; the last copy that passes is taken.
        for target in sorted(SEARCH_COPY_FACES, reverse=True):
            if 2 * target > len(self.faces) or target >= len(copy.faces):
                continue
            v, f = fast_simplification.simplify(copy.vertices, copy.faces.astype(np.int32),
                                                1 - target / len(copy.faces), agg=SEARCH_COPY_AGGRESSIVENESS)
            if 2 * len(f) > len(self.faces):
                break  # the decimator cannot even halve it (many small bodies, non-manifold edges)
            smaller = SilhouetteMesh.of(v, f, None)
            if min(smaller.render(T, probe).iou(s) for T, s in zip(poses, full, strict=True)) < SEARCH_COPY_MIN_IOU:
                break
            copy = smaller
        return copy

    def warm_up(self) -> None:
        """One small render, so that numba loads (or compiles) the renderer for these arrays now:
        the first call in a process costs a few hundred milliseconds, which must not fall in a
        recognition step."""
        if len(self.faces):
            self.render(make_transform(np.eye(3), [0.0, 0.0, 10.0 * self.radius + 1.0]),
                        CameraIntrinsics(16, 16, 16.0, 16.0, 7.5, 7.5))

    def render(self, T_cam_mesh: np.ndarray, camera: CameraIntrinsics) -> Silhouette:
        """The silhouette of the mesh placed at T_cam_mesh (same rules as `rasterize_silhouette`)."""
        R, t = T_cam_mesh[:3, :3], T_cam_mesh[:3, 3]
        shape = (camera.height, camera.width)
        if len(self.faces) == 0:
            return Silhouette.empty(shape)
        if t[2] - self.radius <= NEAR_PLANE:
            # Some vertex may lie behind the near plane: the general rasteriser leaves those faces out.
            return rasterize_silhouette_cropped(self.vertices @ R.T + t, self.faces, camera, self.closed)
        centre = -R.T @ t  # the camera centre in the mesh's frame
        tolerance = EDGE_ON * (float(np.linalg.norm(centre)) + self.radius) ** 3
        row, col, crop = render_outline(
            self.normals, self.offsets, self.pair_faces, self.pair_sense, self.pair_ends, self.other_ends,
            self.other_edge, self.other_face, self.other_sense, self.vertices, self.closed,
            np.ascontiguousarray(R, dtype=np.float64), np.ascontiguousarray(t, dtype=np.float64),
            float(camera.fx), float(camera.fy), float(camera.cx), float(camera.cy), shape[0], shape[1], tolerance)
        return Silhouette(shape, row, col, crop)
