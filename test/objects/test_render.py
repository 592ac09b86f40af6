"""The exact rasteriser against pyrender, and its fill rule."""

import numpy as np
import pytest

from fd_active_recog.geometry.frames import make_transform, random_rotation
from fd_active_recog.objects.models import build_model, make_primitive
from fd_active_recog.objects.render import ShadedRenderer, rasterize_silhouette, render_model_silhouette, silhouette_iou


def test_rasteriser_agrees_with_pyrender(models, camera, rng):
    renderer = ShadedRenderer(camera)
    scores = []
    for model in models:
        for _ in range(3):
            T = make_transform(random_rotation(rng), [rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), 0.4])
            ours = render_model_silhouette(model.vertices, model.faces, T, camera)
            theirs = renderer.render(model.vertices, model.faces, T).mask
            scores.append(silhouette_iou(ours, theirs))
    assert min(scores) >= 0.98, scores


def test_overlapping_triangles_leave_no_holes(camera):
    # A closed box seen face-on: front and back faces overlap everywhere inside.
    box = build_model("box", make_primitive("cube", size=0.1), "box")
    mask = render_model_silhouette(box.vertices, box.faces, make_transform(np.eye(3), [0, 0, 0.5]), camera)
    ys, xs = np.nonzero(mask)
    assert mask.sum() == (xs.max() - xs.min() + 1) * (ys.max() - ys.min() + 1)
    half = camera.fx * 0.05 / 0.45
    assert xs.max() - xs.min() + 1 == pytest.approx(2 * half, abs=1.0)


def _pixel_points(camera, points_px: np.ndarray, z: float = 1.0) -> np.ndarray:
    """Points in the optical frame at depth z that project to the given pixel coordinates."""
    x = (points_px[:, 0] - camera.cx) * z / camera.fx
    y = (points_px[:, 1] - camera.cy) * z / camera.fy
    return np.column_stack([x, y, np.full(len(points_px), z)])


def test_pixel_centre_rule_is_exact(camera):
    # One triangle covering pixel centres (u, v) with u + v <= 20 from (0, 0).
    verts = _pixel_points(camera, np.array([[0, 0], [20.5, 0], [0, 20.5]], float))
    mask = rasterize_silhouette(verts, np.array([[0, 1, 2]]), camera)
    u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    expected = (u + v <= 20.5) & (u >= 0) & (v >= 0)
    assert (mask.astype(bool) == expected).all()


def test_objects_behind_the_camera_are_not_drawn(camera):
    box = build_model("box", make_primitive("cube", size=0.1), "box")
    mask = render_model_silhouette(box.vertices, box.faces, make_transform(np.eye(3), [0, 0, -0.5]), camera)
    assert mask.sum() == 0


def test_closed_meshes_are_detected():
    cube = make_primitive("cube", size=0.1)
    assert build_model("cube", cube, "p").closed
    inverted = cube.copy()
    inverted.invert()  # inward faces: culling by winding would draw the wrong half
    assert not build_model("inverted", inverted, "p").closed
    open_box = cube.copy()
    open_box.update_faces(np.arange(len(open_box.faces)) != 0)  # one triangle missing
    assert not build_model("open", open_box, "p").closed


def test_front_faces_of_a_closed_mesh_give_the_whole_silhouette(models, camera, rng):
    closed = [m for m in models if m.closed]
    assert len(closed) >= 3
    for m in closed:
        for _ in range(5):
            T = make_transform(random_rotation(rng), [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.45])
            all_faces = render_model_silhouette(m.vertices, m.faces, T, camera)
            front = render_model_silhouette(m.vertices, m.faces, T, camera, closed=True)
            assert np.array_equal(all_faces, front)
    # An open mesh must not be culled: its back faces show through the hole.
    cup = build_model("cup", make_primitive("cube", size=0.1), "p")
    T = make_transform(np.eye(3), [0, 0, 0.4])
    faces = cup.faces[np.abs(cup.vertices[cup.faces].mean(axis=1)[:, 2] + 0.05) > 1e-9]  # no face at z = -0.05
    culled = render_model_silhouette(cup.vertices, faces, T, camera, closed=True)
    assert culled.sum() < render_model_silhouette(cup.vertices, faces, T, camera).sum()


def _covered_centres(u: np.ndarray, v: np.ndarray, triangles: np.ndarray, width: int, height: int) -> np.ndarray:
    """Reference fill: pixel centres inside at least one projected triangle, tested one by one
    (centres exactly on an edge count, which random vertices never produce)."""
    px, py = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    covered = np.zeros((height, width), bool)
    for a, b, c in triangles:
        if (u[b] - u[a]) * (v[c] - v[a]) == (u[c] - u[a]) * (v[b] - v[a]):
            continue  # no area: covers no centre (off a measure-zero line)
        d = [(u[j] - u[i]) * (py - v[i]) - (v[j] - v[i]) * (px - u[i]) for i, j in ((a, b), (b, c), (c, a))]
        covered |= ((d[0] >= 0) & (d[1] >= 0) & (d[2] >= 0)) | ((d[0] <= 0) & (d[1] <= 0) & (d[2] <= 0))
    return covered


@pytest.mark.parametrize("seed", range(8))
def test_rasteriser_fills_the_union_of_any_triangle_soup(seed):
    # Triangles over a small pool of shared vertices, wound either way, overlapping, some
    # degenerate and some running off the image: the outline-only scan must still cover
    # exactly the pixel centres that some triangle covers.
    from fd_active_recog.geometry.camera import CameraIntrinsics

    rng = np.random.default_rng(seed)
    camera = CameraIntrinsics(80, 60, 70.0, 70.0, 39.5, 29.5)
    pool = np.column_stack([rng.uniform(-0.7, 0.7, 12), rng.uniform(-0.55, 0.55, 12), rng.uniform(0.8, 1.5, 12)])
    faces = rng.integers(0, len(pool), size=(int(rng.integers(1, 25)), 3))
    faces[0] = [0, 0, 1]  # a degenerate face
    mask = rasterize_silhouette(pool, faces, camera)
    u = camera.fx * pool[:, 0] / pool[:, 2] + camera.cx
    v = camera.fy * pool[:, 1] / pool[:, 2] + camera.cy
    expected = _covered_centres(u, v, faces, camera.width, camera.height)
    assert np.array_equal(mask.astype(bool), expected)


def test_edge_tables_follow_the_face_array_not_its_address(camera):
    from fd_active_recog.objects.render import mesh_edges

    box = build_model("box", make_primitive("cube", size=0.1), "box")
    assert mesh_edges(box.faces) is mesh_edges(box.faces)
    T = make_transform(random_rotation(np.random.default_rng(0)), [0, 0, 0.5])
    vertices_cam = box.vertices @ T[:3, :3].T + T[:3, 3]
    u = camera.fx * vertices_cam[:, 0] / vertices_cam[:, 2] + camera.cx
    v = camera.fy * vertices_cam[:, 1] / vertices_cam[:, 2] + camera.cy
    rng = np.random.default_rng(1)
    for _ in range(20):
        # Fresh face arrays, freed at once, so that later ones may get an earlier one's address:
        # each must still be drawn from its own edges.
        faces = box.faces[rng.permutation(len(box.faces))[: rng.integers(1, len(box.faces))]].copy()
        expected = _covered_centres(u, v, faces, camera.width, camera.height)
        assert np.array_equal(rasterize_silhouette(vertices_cam, faces, camera).astype(bool), expected)


def test_centres_on_the_outline_count_on_its_left_and_top_edges_only():
    # A square from pixel 2.0 to 5.0 (its edges through pixel centres): 3 x 3 centres, as many
    # as its area, so a face-on box at a whole-numbered principal point keeps its size.
    from fd_active_recog.geometry.camera import CameraIntrinsics

    camera = CameraIntrinsics(10, 10, 500.0, 500.0, 4.0, 4.0)
    square = _pixel_points(camera, np.array([[2.0, 2.0], [5.0, 2.0], [5.0, 5.0], [2.0, 5.0]]))
    mask = rasterize_silhouette(square, np.array([[0, 1, 2], [0, 2, 3]]), camera)
    assert np.array_equal(np.argwhere(mask), [[r, c] for r in (2, 3, 4) for c in (2, 3, 4)])


def test_a_sliver_at_the_level_of_rounding_leaves_no_hole():
    # A sliver about 1e-13 px wide across a pixel centre, over a large triangle: with the sign
    # of its area lost to rounding it would subtract one layer where the large triangle adds one.
    from fd_active_recog.geometry.camera import CameraIntrinsics

    camera = CameraIntrinsics(40, 40, 1.0, 1.0, 0.0, 0.0)
    points = np.array([[-5.0, -5.0], [100.0, -5.0], [-5.0, 100.0], [9.918251107644455, 16.429109084284285],
                       [19.143390893077104, 19.696594538220477], [28.368530678509757, 22.96407999215667]])
    mask = rasterize_silhouette(np.column_stack([points, np.ones(6)]), np.array([[0, 1, 2], [3, 4, 5]]), camera)
    assert mask.all()


def test_a_face_array_edited_in_place_gets_a_new_edge_table(camera):
    box = build_model("box", make_primitive("cube", size=0.1), "box")
    T = make_transform(random_rotation(np.random.default_rng(2)), [0, 0, 0.5])
    faces = box.faces.copy()
    render_model_silhouette(box.vertices, faces, T, camera)
    faces[: len(faces) // 2] = faces[0]  # same array, other triangles
    fresh = render_model_silhouette(box.vertices, faces.copy(), T, camera)
    assert np.array_equal(render_model_silhouette(box.vertices, faces, T, camera), fresh)
