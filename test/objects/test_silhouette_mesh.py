"""The prepared silhouette mesh renders what the general rasteriser renders, pixel for pixel."""

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from fd_active_recog.geometry.camera import CameraIntrinsics
from fd_active_recog.geometry.frames import make_transform, random_rotation
from fd_active_recog.objects.models import build_model, make_primitive
from fd_active_recog.objects.render import Silhouette, rasterize_silhouette, silhouette_iou
from fd_active_recog.objects.silhouette_mesh import SEARCH_COPY_MIN_FACES, SEARCH_COPY_MIN_IOU, SilhouetteMesh
from fd_active_recog.silhouette.verify import silhouette_moments

CAMERA = CameraIntrinsics(160, 120, 140.0, 140.0, 79.5, 59.5)


def _soup(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    # As an STL file stores a mesh: three vertices of its own for every face.
    return mesh.vertices[mesh.faces].reshape(-1, 3), np.arange(3 * len(mesh.faces)).reshape(-1, 3)


def _meshes(rng: np.random.Generator) -> list[tuple[str, np.ndarray, np.ndarray]]:
    torus = trimesh.creation.torus(0.05, 0.02, major_sections=24, minor_sections=12)
    box = trimesh.creation.box(extents=[0.08, 0.05, 0.12])
    open_cup = trimesh.creation.cylinder(0.04, 0.1, sections=24)
    keep = open_cup.face_normals[:, 2] < 0.9  # no lid
    flipped = box.faces.copy()
    flipped[::3] = flipped[::3, ::-1]  # inconsistent winding
    noisy = trimesh.creation.icosphere(3, 0.05)
    noisy.vertices += rng.normal(0, 0.002, noisy.vertices.shape)
    return [("torus", torus.vertices, torus.faces), ("box", box.vertices, box.faces),
            ("open cup", open_cup.vertices, open_cup.faces[keep]), ("inconsistent box", box.vertices, flipped),
            ("noisy sphere", noisy.vertices, noisy.faces), ("torus soup", *_soup(torus)),
            ("cup soup", *_soup(trimesh.Trimesh(open_cup.vertices, open_cup.faces[keep])))]


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_renders_equal_the_general_rasteriser(seed):
    rng = np.random.default_rng(seed)
    for name, vertices, faces in _meshes(rng):
        mesh = SilhouetteMesh.of(vertices, faces)
        tm = trimesh.Trimesh(vertices, faces, process=False)
        closed = tm.is_watertight and tm.is_winding_consistent and tm.volume > 0  # as models.build_model
        T = make_transform(random_rotation(rng), [rng.uniform(-0.04, 0.04), rng.uniform(-0.03, 0.03),
                                                  rng.uniform(0.12, 0.5)])
        expected = rasterize_silhouette(vertices @ T[:3, :3].T + T[:3, 3], faces, CAMERA, closed)
        got = mesh.render(T, CAMERA).full()
        assert np.array_equal(got, expected), (name, int((got != expected).sum()))


def test_welding_makes_a_soup_closed_and_its_outline_short():
    torus = trimesh.creation.torus(0.05, 0.02, major_sections=24, minor_sections=12)
    soup = SilhouetteMesh.of(*_soup(torus))
    assert soup.closed and len(soup.vertices) == len(torus.vertices) and len(soup.other_ends) == 0
    cup = trimesh.creation.cylinder(0.04, 0.1, sections=24)
    open_cup = SilhouetteMesh.of(cup.vertices, cup.faces[cup.triangles_center[:, 2] < 0.04])
    assert not open_cup.closed and len(open_cup.other_ends) == 24  # the rim


def test_a_pose_through_the_near_plane_drops_the_faces_behind_it():
    box = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    mesh = SilhouetteMesh.of(box.vertices, box.faces)
    T = make_transform(np.eye(3), [0.0, 0.0, 0.02])  # the camera inside the box's bounding sphere
    expected = rasterize_silhouette(box.vertices + T[:3, 3], box.faces, CAMERA, True)
    assert np.array_equal(mesh.render(T, CAMERA).full(), expected)


def test_cropped_overlap_area_and_moments_equal_the_whole_frame_ones(rng):
    model = build_model("prism", make_primitive("prism", side=0.06, length=0.1), "p")
    a, b = (model.silhouette_mesh.render(make_transform(random_rotation(rng), [0.01 * k, 0.0, 0.4]), CAMERA)
            for k in (0, 1))
    full_a, full_b = a.full(), b.full()
    assert a.iou(b) == pytest.approx(silhouette_iou(full_a, full_b))
    assert a.iou(full_b.astype(bool)) == pytest.approx(silhouette_iou(full_a, full_b))
    assert a.area == full_a.sum()
    area, centroid = a.moments()
    expected_area, expected_centroid = silhouette_moments(full_a)
    assert area == expected_area and np.allclose(centroid, expected_centroid)
    empty = Silhouette.empty((CAMERA.height, CAMERA.width))
    assert empty.area == 0 and empty.iou(empty) == 0.0 and not empty.touches_border()
    far = model.silhouette_mesh.render(make_transform(np.eye(3), [0.2, 0.0, 0.4]), CAMERA)
    assert far.touches_border() and far.area == far.full().sum()


def _rough_ball(rng: np.random.Generator, radius: float = 0.05) -> SilhouetteMesh:
    # 20,480 faces with scanner-like roughness: many folds, so a render's live edges are many.
    ball = trimesh.creation.icosphere(5, radius)
    bumps = rng.normal(0, 0.002 * radius, (len(ball.vertices), 1))
    return SilhouetteMesh.of(ball.vertices + ball.vertex_normals * bumps, ball.faces)


def test_a_large_mesh_searches_on_a_decimated_copy_that_keeps_its_silhouettes(rng):
    mesh = _rough_ball(rng)
    copy = mesh.search_mesh
    assert copy is not mesh and 2 * len(copy.faces) <= len(mesh.faces)
    # Checked from 20 directions when it was made; it holds from others too.
    for _ in range(10):
        T = make_transform(random_rotation(rng), [rng.uniform(-0.03, 0.03), 0.0, 0.3])
        assert copy.render(T, CAMERA).iou(mesh.render(T, CAMERA)) >= SEARCH_COPY_MIN_IOU - 0.01


def test_small_meshes_and_meshes_the_decimator_cannot_halve_search_on_themselves():
    torus = trimesh.creation.torus(0.05, 0.02, major_sections=24, minor_sections=12)
    small = SilhouetteMesh.of(torus.vertices, torus.faces)
    assert len(small.faces) <= SEARCH_COPY_MIN_FACES and small.search_mesh is small
    # 2,500 separate tetrahedra: no decimation keeps them, so no copy passes.
    corners = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]) * 0.002
    tetra = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    grid = np.stack(np.meshgrid(*[np.arange(14) * 0.006] * 3), -1).reshape(-1, 3)[:2500]
    vertices = (grid[:, None, :] + corners).reshape(-1, 3)
    faces = (tetra + 4 * np.arange(len(grid))[:, None, None]).reshape(-1, 3)
    many = SilhouetteMesh.of(vertices - vertices.mean(0), faces)
    assert len(many.faces) > SEARCH_COPY_MIN_FACES and many.search_mesh is many


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_face_planes_are_the_cross_products(seed):
    from fd_active_recog.objects.outline_kernel import face_planes

    rng = np.random.default_rng(seed)
    vertices = rng.normal(size=(30, 3))
    faces = rng.integers(0, 30, (50, 3))
    A, B, C = (vertices[faces[:, k]] for k in range(3))
    n = np.cross(B - A, C - A)
    normals, offsets = face_planes(vertices, faces)
    np.testing.assert_allclose(normals, n, atol=1e-12)
    np.testing.assert_allclose(offsets, np.einsum("ij,ij->i", n, A), atol=1e-12)


def test_a_moved_mesh_renders_as_a_fresh_one():
    # A deforming mesh of one topology: a torus bent about an axis, then straightened.
    torus = trimesh.creation.torus(0.05, 0.02, major_sections=24, minor_sections=12)
    first = np.asarray(torus.vertices)
    later = first * [1.3, 0.8, 1.1] + 0.01 * np.sin(20 * first[:, [1, 2, 0]])
    moved = SilhouetteMesh.of(first, torus.faces, closed=True, weld=False).moved(later)
    fresh = SilhouetteMesh.of(later, torus.faces, closed=True, weld=False)
    np.testing.assert_allclose(moved.normals, fresh.normals, atol=1e-15)
    np.testing.assert_allclose(moved.offsets, fresh.offsets, atol=1e-15)
    assert moved.radius == pytest.approx(fresh.radius)
    T = make_transform(random_rotation(np.random.default_rng(1)), [0.0, 0.0, 0.4])
    assert np.array_equal(moved.render(T, CAMERA).full(), rasterize_silhouette(later @ T[:3, :3].T + T[:3, 3],
                                                                                torus.faces, CAMERA, True))
    welded = SilhouetteMesh.of(first, torus.faces)
    # A welded mesh is moved through the input vertex each welded one came from.
    assert np.array_equal(welded.moved(first).vertices, welded.vertices)
    assert np.array_equal(welded.moved(later).vertices, later[welded.source])
    fields = ("vertices", "faces", "closed", "normals", "offsets", "radius", "pair_ends", "pair_faces",
              "pair_sense", "other_ends", "other_edge", "other_face", "other_sense")
    bare = SilhouetteMesh(*(getattr(welded, f) for f in fields))
    with pytest.raises(ValueError, match="cannot be moved"):
        bare.moved(first)
