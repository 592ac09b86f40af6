"""Render -> recognise round trips: identity, pose, size cue, flags."""

import numpy as np
import pytest

from fd_active_recog.geometry.frames import make_transform, rot_z, rotation_angle_deg
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import build_model, make_primitive
from fd_active_recog.objects.render import render_model_silhouette, silhouette_iou
from fd_active_recog.objects.scenes import SceneRenderer, random_pose
from fd_active_recog.silhouette.database import BuildSettings, build_database
from fd_active_recog.silhouette.recognizer import RecognizerParams, SingleViewRecognizer


def test_exact_database_view_gives_exact_pose(small_db, models, camera):
    rec = SingleViewRecognizer(small_db, RecognizerParams(refine=False))
    bunny = models[0]
    R_obj_cam = small_db.view_rotations()
    for view, phi in [(3, 0.0), (150, 1.2), (301, -2.5)]:
        R = rot_z(phi) @ R_obj_cam[view].T
        T_centred = make_transform(R, [0.0, 0.0, 0.42])
        mask = render_model_silhouette(bunny.vertices, bunny.faces, T_centred, camera)
        from fd_active_recog.silhouette.contour import contour_from_mask

        result = rec.recognize_contour(contour_from_mask(mask).polygon, camera)
        best = result.candidates[0]
        assert best.object == "bunny" and best.view == view
        T_true = T_centred @ make_transform(np.eye(3), -bunny.centre)
        assert rotation_angle_deg(best.T_cam_obj[:3, :3], T_true[:3, :3]) < 0.5
        assert np.linalg.norm(best.T_cam_obj[:3, 3] - T_true[:3, 3]) < 0.01


def test_off_grid_rendered_scenes_are_recognised(small_db, models, camera):
    rng = np.random.default_rng(7)
    renderer = SceneRenderer(camera)
    rec = SingleViewRecognizer(small_db)
    right, ious = 0, []
    n = 0
    for _ in range(4):
        for m in models:
            scene = renderer.render(m, random_pose(rng, camera), rng)
            result = rec.recognize(scene.image, camera)
            n += 1
            right += result.candidates[0].object == m.name
            assert m.name in result.objects
            c = next(c for c in result.candidates if c.object == m.name)
            est = render_model_silhouette(m.vertices + m.centre, m.faces, c.T_cam_obj, camera)
            ious.append(silhouette_iou(est, scene.mask))
            assert set(result.timings_ms) >= {"contour", "descriptors", "identification", "pose", "total"}
    assert right / n >= 0.9
    assert np.median(ious) >= 0.93


def test_clustering_keeps_the_true_object(small_db, models, camera):
    rng = np.random.default_rng(3)
    renderer = SceneRenderer(camera)
    with_clusters = SingleViewRecognizer(small_db, RecognizerParams(use_clusters=True))
    without = SingleViewRecognizer(small_db, RecognizerParams(use_clusters=False))
    for m in models:
        scene = renderer.render(m, random_pose(rng, camera), rng)
        a = with_clusters.recognize(scene.image, camera)
        b = without.recognize(scene.image, camera)
        assert a.candidates[0].object == b.candidates[0].object


def test_size_cue_separates_objects_that_differ_only_in_size(camera):
    balls = [
        build_model(f"ball_{int(r * 200)}cm", make_primitive("sphere", radius=r), "p") for r in (0.03, 0.04, 0.05)
    ]
    db = build_database(balls, view_sphere_for_count(80), BuildSettings(chi=0.5, clusters=5), progress=False)
    rec = SingleViewRecognizer(db)
    rng = np.random.default_rng(0)
    renderer = SceneRenderer(camera)
    for ball in balls:
        for _ in range(3):
            T = random_pose(rng, camera)
            scene = renderer.render(ball, T, rng)
            result = rec.recognize(scene.image, camera, distance=float(np.linalg.norm(T[:3, 3])))
            assert result.candidates[0].object == ball.name
            assert result.candidates[0].size_ratio == pytest.approx(1.0, abs=0.05)
            assert len(result.objects) == 1


def test_size_cue_ranks_the_identification_candidates(camera):
    # Two cubes 20 % apart in size, both plausible at the known distance. Their silhouettes are
    # the same shape, so ranked by shape alone the one candidate the pose step may take is a
    # coin toss between them; ranked with the size penalty it is the cube of the right size.
    cubes = [build_model(f"cube_{s}", make_primitive("cube", size=s / 100), "p") for s in (10, 12)]
    db = build_database(cubes, view_sphere_for_count(80), BuildSettings(chi=0.5, clusters=5), progress=False)
    rec = SingleViewRecognizer(db, RecognizerParams(max_pose_candidates=1, views_per_object=1))
    rng = np.random.default_rng(5)
    renderer = SceneRenderer(camera)
    for cube in cubes * 4:
        T = random_pose(rng, camera)
        result = rec.recognize(renderer.render(cube, T, rng).image, camera, distance=float(np.linalg.norm(T[:3, 3])))
        assert result.objects == [cube.name]


def test_no_object_and_too_small(small_db, camera):
    rec = SingleViewRecognizer(small_db)
    empty = np.full((480, 640, 3), 60, np.uint8)
    result = rec.recognize(empty, camera)
    assert result.flags["no_object"] and result.candidates == [] and result.error
    tiny = empty.copy()
    tiny[240:245, 320:325] = 250
    result = rec.recognize(tiny, camera)
    assert result.flags["too_small"] and result.candidates == []


def test_ambiguity_flag(small_db, models, camera):
    # A cube seen face-on is a square: its four in-plane rotations are distinct poses.
    cube = models[2]
    rec = SingleViewRecognizer(small_db)
    T = make_transform(np.eye(3), [0, 0, 0.45])
    mask = render_model_silhouette(cube.vertices, cube.faces, T, camera)
    from fd_active_recog.silhouette.contour import contour_from_mask

    result = rec.recognize_contour(contour_from_mask(mask).polygon, camera)
    assert result.ambiguous
    assert result.candidates[0].object == "cube"


def test_json_shape(small_db, models, camera, rng):
    scene = SceneRenderer(camera).render(models[1], random_pose(rng, camera), rng)
    out = SingleViewRecognizer(small_db).recognize(scene.image, camera).to_json()
    c = out["candidates"][0]
    assert {"object", "score", "pose"} <= set(c)
    T = np.array(c["pose"]["matrix"])
    assert T.shape == (4, 4) and np.allclose(T[3], [0, 0, 0, 1])
    assert "total" in out["timings_ms"]
