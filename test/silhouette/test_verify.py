"""Silhouette verification: mesh fits re-rank ambiguous views, hold a known distance, and stay
out of the way when they are not needed or not possible."""

import json

import cv2
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from fd_active_recog.cli import main
from fd_active_recog.errors import ConfigError, ImageError
from fd_active_recog.geometry.camera import CameraIntrinsics
from fd_active_recog.geometry.frames import make_transform
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import build_model, make_primitive
from fd_active_recog.objects.render import render_model_silhouette
from fd_active_recog.objects.scenes import SceneRenderer, random_pose
from fd_active_recog.silhouette.database import BuildSettings, build_database
from fd_active_recog.silhouette.recognizer import RecognizerParams, SingleViewRecognizer, full_search_params
from fd_active_recog.silhouette.refine import ObservedView, RefineParams, refine_pose
from fd_active_recog.silhouette.verify import (
    MomentMatchedFit,
    VerifyParams,
    distinct_poses,
    distinct_starts,
    fit_objects,
    silhouette_moments,
    undistorted_mask,
)


def test_verification_corrects_look_alikes_that_descriptors_confuse(look_alikes, camera):
    objects, db = look_alikes
    plain, verified = SingleViewRecognizer(db), SingleViewRecognizer(db, models=objects)
    full = SingleViewRecognizer(db, full_search_params(RecognizerParams()))
    rng = np.random.default_rng(0)
    renderer = SceneRenderer(camera)
    right_plain = right_verified = 0
    for _ in range(12):
        for m in objects:
            scene = renderer.render(m, random_pose(rng, camera), rng)
            a, b = plain.recognize(scene.image, camera), verified.recognize(scene.image, camera)
            right_plain += a.objects[0] == m.name
            right_verified += b.objects[0] == m.name
            assert not a.verified and all(c.iou is None for c in a.candidates)
            if b.verified:
                assert "verify" in b.timings_ms
                # The leading candidate carries the fitted pose, and overlaps the silhouette well.
                best = b.candidates[0]
                mask = render_model_silhouette(objects[best.object_index].vertices + objects[best.object_index].centre,
                                               objects[best.object_index].faces, best.T_cam_obj, camera) > 0
                truth = scene.mask > 0
                assert (mask & truth).sum() / (mask | truth).sum() == pytest.approx(best.iou, abs=0.03)
                # Re-ranked, not pruned: the objects of the full search, in another order.
                assert sorted(b.objects) == sorted(full.recognize(scene.image, camera).objects)
    assert right_verified >= right_plain + 4 and right_verified >= 18


def test_verification_follows_cost_ratio_and_its_switch(look_alikes, camera):
    objects, db = look_alikes
    rng = np.random.default_rng(3)
    renderer, plain = SceneRenderer(camera), SingleViewRecognizer(db)
    scene = next(s for s in (renderer.render(objects[0], random_pose(rng, camera), rng) for _ in range(50))
                 if len(plain.recognize(s.image, camera).objects) > 1)
    never = SingleViewRecognizer(db, RecognizerParams(verify=VerifyParams(cost_ratio=1.0)), objects)
    always = SingleViewRecognizer(db, RecognizerParams(verify=VerifyParams(cost_ratio=1e9)), objects)
    off = SingleViewRecognizer(db, RecognizerParams(verify=VerifyParams(enabled=False)), objects)
    r = always.recognize(scene.image, camera)
    assert len(r.objects) > 1 and r.verified
    assert not off.recognize(scene.image, camera).verified
    assert not never.recognize(scene.image, camera).verified  # a runner-up costing no more than the best: none


@pytest.mark.parametrize("budget", [40, 150])
def test_a_verification_never_renders_more_than_its_budget_and_repeats_itself(look_alikes, camera, monkeypatch,
                                                                             budget):
    from fd_active_recog.objects.silhouette_mesh import SilhouetteMesh

    objects, db = look_alikes
    rng = np.random.default_rng(3)
    renderer, plain = SceneRenderer(camera), SingleViewRecognizer(db)
    scene = next(s for s in (renderer.render(objects[0], random_pose(rng, camera), rng) for _ in range(50))
                 if len(plain.recognize(s.image, camera).objects) > 1)
    renders = []
    real_render = SilhouetteMesh.render

    def counted(self, T, cam):
        if renders:  # the recognizer's warm-up render at start belongs to no verification
            renders[-1] += 1
        return real_render(self, T, cam)

    monkeypatch.setattr(SilhouetteMesh, "render", counted)
    rec = SingleViewRecognizer(db, RecognizerParams(verify=VerifyParams(cost_ratio=1e9, max_renders=budget)),
                               objects)
    results = []
    for _ in range(2):
        renders.append(0)
        results.append(rec.recognize(scene.image, camera))
    assert all(r.verified for r in results) and 0 < renders[0] <= budget and renders[0] == renders[1]
    a, b = results
    assert a.objects == b.objects and [c.iou for c in a.candidates] == [c.iou for c in b.candidates]
    renders.append(0)
    unbounded = SingleViewRecognizer(db, RecognizerParams(verify=VerifyParams(cost_ratio=1e9, max_renders=10**6)),
                                     objects).recognize(scene.image, camera)
    assert unbounded.verified and renders[-1] > budget


def test_ties_keep_the_descriptors_choice(look_alikes, camera):
    objects, db = look_alikes
    plain = SingleViewRecognizer(db)
    tied = SingleViewRecognizer(db, RecognizerParams(verify=VerifyParams(tie_iou=0.99, full_search=False)), objects)
    rng = np.random.default_rng(0)
    renderer, verified = SceneRenderer(camera), 0
    for _ in range(6):
        for m in objects:
            scene = renderer.render(m, random_pose(rng, camera), rng)
            a, b = plain.recognize(scene.image, camera), tied.recognize(scene.image, camera)
            assert b.objects[0] == a.objects[0]
            verified += b.verified
    assert verified >= 3


def test_a_verified_view_is_searched_again_over_the_whole_database(look_alikes, camera):
    # Small clusters and only the nearest one kept: the quick search often leaves objects out,
    # the true one too. Every pose candidate stays in the set, so the sets show what was searched.
    objects, _ = look_alikes
    cone = build_model("cone", make_primitive("cone", radius=0.05, height=0.12), "p")
    three = [*objects, cone]
    db = build_database(three, view_sphere_for_count(80), BuildSettings(chi=0.5, clusters=20), progress=False)
    narrow = {"epsilon": 0.0, "identify_ratio": 1e3, "fine_ratio": 1e3, "max_candidates": 100}
    quick = SingleViewRecognizer(db, RecognizerParams(**narrow))
    full = SingleViewRecognizer(db, full_search_params(RecognizerParams(**narrow)))
    with_full = SingleViewRecognizer(db, RecognizerParams(**narrow, verify=VerifyParams(cost_ratio=1e9)), three)
    without = SingleViewRecognizer(
        db, RecognizerParams(**narrow, verify=VerifyParams(cost_ratio=1e9, full_search=False)), three)
    # Without the cone's mesh, a full set that needs it gives way to the quick set, when that one does not.
    no_cone = SingleViewRecognizer(db, RecognizerParams(**narrow, verify=VerifyParams(cost_ratio=1e9)),
                                   [*objects, None])
    rng = np.random.default_rng(5)
    renderer, verified, recovered, fell_back = SceneRenderer(camera), 0, 0, 0
    for _ in range(5):
        for m in three:
            image = renderer.render(m, random_pose(rng, camera), rng).image
            a, b = with_full.recognize(image, camera), without.recognize(image, camera)
            assert a.verified == b.verified  # the quick search decides whether to verify
            if not b.verified:
                continue
            verified += 1
            assert sorted(b.objects) == sorted(quick.recognize(image, camera).objects)
            assert sorted(a.objects) == sorted(full.recognize(image, camera).objects) and len(set(a.objects)) == 3
            recovered += m.name in a.objects and m.name not in b.objects
            if "cone" not in b.objects:
                c = no_cone.recognize(image, camera)
                assert c.verified and sorted(c.objects) == sorted(b.objects)
                fell_back += 1
    assert verified >= 5 and recovered >= 1 and fell_back >= 1


def test_moment_matching_puts_the_silhouette_on_the_observed_one(look_alikes, camera):
    box = look_alikes[0][1]
    T_true = make_transform(Rotation.from_euler("xyz", [0.4, 0.3, 0.2]).as_matrix(), [0.03, -0.02, 0.5])
    observed = render_model_silhouette(box.vertices, box.faces, T_true, camera) > 0
    # 1.5 cm to the side and 8 % too far: the silhouette is shifted and too small.
    off = make_transform(T_true[:3, :3], T_true[:3, 3] * 1.08 + [0.015, 0.0, 0.0])
    fit = MomentMatchedFit(box, observed, camera)
    assert fit.iou(off) < 0.8
    matched = fit.matched(fit.matched(off))
    assert fit.iou(matched) > 0.99
    assert np.linalg.norm(matched[:3, 3] - T_true[:3, 3]) < 0.002
    area, centroid = silhouette_moments(render_model_silhouette(box.vertices, box.faces, matched, camera))
    assert area == pytest.approx(observed.sum(), rel=0.01)
    assert np.allclose(centroid, silhouette_moments(observed)[1], atol=0.3)
    # At a known distance only the centroid is matched, and the distance is kept.
    held_fit = MomentMatchedFit(box, observed, camera, distance=0.6)
    held = held_fit.matched(held_fit.matched(off))
    assert np.linalg.norm(held[:3, 3]) == pytest.approx(0.6)
    held_centroid = silhouette_moments(render_model_silhouette(box.vertices, box.faces, held, camera))[1]
    assert np.allclose(held_centroid, silhouette_moments(observed)[1], atol=0.5)


def _no_moment_search(*args, **kwargs):
    raise AssertionError("the moment-matched search ran")


def test_a_silhouette_cut_by_the_border_gets_the_6dof_search(look_alikes, camera, monkeypatch):
    # Its moments are those of the visible part: matching them would drag the pose off.
    monkeypatch.setattr(MomentMatchedFit, "search", _no_moment_search)
    box = look_alikes[0][1]
    T_true = make_transform(Rotation.from_euler("xyz", [0.4, 0.3, 0.2]).as_matrix(), [0.28, 0.0, 0.5])
    observed = render_model_silhouette(box.vertices, box.faces, T_true, camera) > 0
    assert observed[:, -1].any() and observed[:, 0].sum() == 0
    assert not MomentMatchedFit(box, observed, camera).usable
    start = T_true @ make_transform(Rotation.from_euler("z", 4, degrees=True).as_matrix(), [0.01, 0.005, 0.0])
    [fit] = fit_objects([(1, [start @ make_transform(np.eye(3), -box.centre)])], observed, camera, look_alikes[0][:2])
    assert fit.iou > 0.97
    assert np.linalg.norm(fit.T_cam_obj[:3, 3] + fit.T_cam_obj[:3, :3] @ box.centre - T_true[:3, 3]) < 0.005


def test_a_cut_that_undistortion_moves_off_the_border_still_counts(look_alikes, camera, monkeypatch):
    # Pincushion distortion undone leaves black edges: the cut silhouette then ends inside the
    # undistorted mask, but the camera's image did cut it.
    monkeypatch.setattr(MomentMatchedFit, "search", _no_moment_search)
    box = look_alikes[0][1]
    lens = CameraIntrinsics(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy,
                            "plumb_bob", (0.3, 0.0, 0.0, 0.0, 0.0))
    T_true = make_transform(Rotation.from_euler("xyz", [0.4, 0.3, 0.2]).as_matrix(), [0.28, 0.0, 0.5])
    raw = render_model_silhouette(box.vertices, box.faces, T_true, camera) > 0
    assert raw[:, -1].any() and not undistorted_mask(raw, lens)[:, -1].any()
    [fit] = fit_objects([(1, [T_true @ make_transform(np.eye(3), -box.centre)])], raw, lens, look_alikes[0][:2])
    assert fit.iou > 0.5


def test_an_empty_silhouette_gives_no_overlap_rather_than_an_error(look_alikes, camera):
    objects = look_alikes[0]
    T = make_transform(np.eye(3), [0.0, 0.0, 0.5])
    fits = fit_objects([(0, [T]), (1, [T])], np.zeros((camera.height, camera.width), bool), camera, objects)
    assert [f.iou for f in fits] == [0.0, 0.0] and fits[0].object_index == 0


def test_the_rotation_search_gets_out_of_the_tilt_and_depth_valley(camera):
    # A rod tilted 10 degrees too far towards the camera, at the depth where its silhouette has
    # the observed size: a search that moves tilt and depth one at a time stalls there.
    rod = build_model("rod", make_primitive("box", extents=[0.03, 0.04, 0.2]), "p")
    T_true = make_transform(Rotation.from_euler("xyz", [1.0, 0.3, 0.2]).as_matrix(), [0.02, -0.01, 0.5])
    observed = render_model_silhouette(rod.vertices, rod.faces, T_true, camera) > 0
    tilted = Rotation.from_rotvec([np.radians(10.0), 0.0, 0.0]).as_matrix() @ T_true[:3, :3]
    fit = MomentMatchedFit(rod, observed, camera)
    start = fit.matched(make_transform(tilted, T_true[:3, 3]))
    _, _, iou_coordinatewise = refine_pose(rod.silhouette_mesh, start, [ObservedView(observed, camera, np.eye(4))],
                                           RefineParams(8.0, 0.05 * rod.radius, 3, 150))
    T, iou = fit.search(start, 8.0, 3, 150)
    assert iou > 0.98 and iou > iou_coordinatewise + 0.01
    assert np.degrees(Rotation.from_matrix(T[:3, :3] @ T_true[:3, :3].T).magnitude()) < 3.0


def test_the_rotation_search_moves_about_the_image_diagonals(camera, monkeypatch):
    # A flat bar lying across the image, tilted 16 degrees about an in-image diagonal: each move
    # about a camera axis also turns its outline in the image, and the search stalls short of the
    # tilt that a move about the diagonal undoes.
    from fd_active_recog.silhouette import verify

    bar = build_model("bar", make_primitive("box", extents=[0.02, 0.05, 0.2]), "p")
    R_true = Rotation.from_euler("zyx", [45, 80, 0], degrees=True).as_matrix()
    T_true = make_transform(R_true, [0.02, -0.01, 0.5])
    observed = render_model_silhouette(bar.vertices, bar.faces, T_true, camera) > 0
    tilted = Rotation.from_rotvec(np.radians(16.0) * np.array([1.0, 1.0, 0.0]) / np.sqrt(2)).as_matrix() @ R_true

    def fit() -> tuple[float, float]:
        search = MomentMatchedFit(bar, observed, camera)
        T, iou = search.search(search.matched(make_transform(tilted, T_true[:3, 3])), 8.0, 3, 150)
        return iou, np.degrees(Rotation.from_matrix(T[:3, :3] @ R_true.T).magnitude())

    iou, angle = fit()
    assert iou > 0.985 and angle < 5.0
    monkeypatch.setattr(verify, "ROTATION_MOVES", verify.ROTATION_MOVES[:6])
    iou_axes, _ = fit()
    assert iou_axes < iou - 0.005


def test_fit_starts_are_distinct_poses():
    R = [Rotation.from_euler("z", a, degrees=True).as_matrix() for a in (0, 5, 30, 32, 90, 180)]
    poses = [make_transform(r, [0, 0, 0.5]) for r in R]
    assert distinct_poses(poses, 4, 20.0) == [0, 2, 4, 5]
    assert distinct_poses(poses, 2, 20.0) == [0, 2]
    assert distinct_poses(poses, 6, 1.0) == [0, 1, 2, 3, 4, 5]
    assert distinct_poses([poses[0], poses[0]], 2, 0.0) == [0, 1]
    # Rounding can put the cosine of a rotation with itself a hair above 1.
    for R in Rotation.random(50, random_state=1).as_matrix():
        assert distinct_poses([make_transform(R, [0, 0, 0.5])] * 2, 2, 0.0) == [0, 1]


def test_symmetric_copies_of_one_pose_are_one_start(camera, monkeypatch):
    # A brick (three different sides) is the same brick turned 180 degrees about any of its axes.
    # Its candidates lead with four such copies of a wrong pose, then the near-true pose: with
    # two starts, the copies must count as one, or the true pose is never fitted.
    from fd_active_recog.silhouette import verify

    brick = build_model("brick", make_primitive("box", extents=[0.05, 0.08, 0.16]), "p")
    T_true = make_transform(Rotation.from_euler("xyz", [0.5, -0.3, 0.4]).as_matrix(), [0.01, 0.02, 0.5])
    observed = render_model_silhouette(brick.vertices, brick.faces, T_true, camera) > 0
    wrong = Rotation.from_euler("y", 60, degrees=True).as_matrix() @ T_true[:3, :3]
    copies = [wrong @ np.diag(d) for d in ([1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1])]
    near = Rotation.from_rotvec(np.radians(10.0) * np.array([0.0, 0.6, 0.8])).as_matrix() @ T_true[:3, :3]
    # The copies' translations differ by a few mm, as those of neighbouring database views do.
    poses = [make_transform(R, T_true[:3, 3] + [0.003 * k, 0.0, 0.006 * k]) for k, R in enumerate([*copies, near])]
    params = VerifyParams(starts_per_object=2, fits_per_object=2)
    picked, _ = distinct_starts(MomentMatchedFit(brick, observed, camera), poses, params)
    assert picked == [0, 4]
    fit = fit_objects([(0, poses)], observed, camera, [brick], params=params)[0]
    assert fit.start == 4 and fit.iou > 0.98
    monkeypatch.setattr(verify, "SAME_START_IOU", 1.01)  # nothing is the same start
    assert distinct_starts(MomentMatchedFit(brick, observed, camera), poses, params)[0] == [0, 1]


def test_a_cylinder_spun_about_its_axis_is_one_start(camera):
    # Any spin about the axis is a copy, not only the ones the tessellation repeats; the probe
    # turns are about the camera's axes, so every copy's probes agree.
    cylinder = build_model("cylinder", make_primitive("cylinder", radius=0.035, height=0.16), "p")
    T_true = make_transform(Rotation.from_euler("xyz", [0.9, 0.2, -0.3]).as_matrix(), [0.0, 0.02, 0.45])
    observed = render_model_silhouette(cylinder.vertices, cylinder.faces, T_true, camera) > 0
    wrong = Rotation.from_euler("x", 50, degrees=True).as_matrix() @ T_true[:3, :3]
    spun = wrong @ Rotation.from_euler("z", 37, degrees=True).as_matrix()
    poses = [make_transform(R, T_true[:3, 3]) for R in (wrong, spun, T_true[:3, :3])]
    params = VerifyParams(starts_per_object=2)
    assert distinct_starts(MomentMatchedFit(cylinder, observed, camera), poses, params)[0] == [0, 2]


def test_a_pose_that_only_looks_the_same_from_here_is_a_start_of_its_own(camera, monkeypatch):
    # A cylinder with a tall handle on one side and a flat lug of the same volume on the other
    # (so the centre stays on the axis), seen with the handle towards the camera or away from
    # it: both hide inside the body's outline, and only a turned view tells the poses apart.
    from fd_active_recog.silhouette import verify

    handle, lug = trimesh.creation.box([0.03, 0.012, 0.05]), trimesh.creation.box([0.03, 0.05, 0.012])
    handle.apply_translation([0.05, 0.0, 0.0])
    lug.apply_translation([-0.05, 0.0, 0.0])
    mug = build_model("mug", trimesh.util.concatenate([trimesh.creation.cylinder(0.04, 0.10, sections=48),
                                                       handle, lug]), "p")
    # Axis up the image, handle towards the camera, rolled in the image.
    facing = np.column_stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    R = Rotation.from_euler("z", 20, degrees=True).as_matrix() @ facing
    away = R @ Rotation.from_euler("z", 180, degrees=True).as_matrix()
    own = make_transform(np.eye(3), -mug.centre)
    poses = [make_transform(Ri, [0.0, 0.0, 0.5]) @ own for Ri in (R, away)]
    observed = render_model_silhouette(mug.vertices, mug.faces, make_transform(R, [0.0, 0.0, 0.5]), camera) > 0
    search = MomentMatchedFit(mug, observed, camera)
    here, turned = (search.probe_silhouettes(T @ np.linalg.inv(own)) for T in poses)
    assert here[0].iou(turned[0]) > 0.999 and here[2].iou(turned[2]) < 0.98
    params = VerifyParams(starts_per_object=2)
    assert distinct_starts(search, poses, params)[0] == [0, 1]
    monkeypatch.setattr(verify, "PROBE_TURNS", verify.PROBE_TURNS[:1])  # this view alone
    assert distinct_starts(MomentMatchedFit(mug, observed, camera), poses, params)[0] == [0]


def test_fitted_poses_are_in_the_mesh_frame(small_db, models, camera):
    # The duck's mesh origin is 6.7 cm from its centre, and it has no symmetry to hide a frame error.
    duck = models[1]
    assert np.linalg.norm(duck.centre) > 0.05
    rec = SingleViewRecognizer(small_db)
    rng = np.random.default_rng(2)
    renderer = SceneRenderer(camera)
    for _ in range(3):
        scene = renderer.render(duck, random_pose(rng, camera), rng)
        r = rec.recognize(scene.image, camera)
        poses = [c.T_cam_obj for c in r.candidates if c.object == duck.name]
        [fit] = fit_objects([(1, poses)], r.contour.mask, camera, models)
        assert fit.iou > 0.95
        # The origin of the mesh's own frame lands where the truth puts it, to a few mm.
        assert np.linalg.norm(fit.T_cam_obj[:3, 3] - scene.T_cam_obj[:3, 3]) < 0.015


def test_the_fit_starts_from_the_best_overlapping_candidate_and_says_so(look_alikes, camera):
    objects, _ = look_alikes
    box = objects[1]
    T_true = make_transform(Rotation.from_euler("xyz", [0.4, 0.3, 0.2]).as_matrix(), [0.02, -0.01, 0.5])
    mask = render_model_silhouette(box.vertices, box.faces, T_true, camera) > 0
    T_own = T_true @ make_transform(np.eye(3), -box.centre)
    far_off = T_own @ make_transform(Rotation.from_euler("x", 90, degrees=True).as_matrix(), [0, 0, 0])
    # The second pose is the first seen from a neighbouring view: not a distinct start, so the
    # true pose is the second start but the third candidate, and `start` counts candidates.
    near_far_off = far_off @ make_transform(Rotation.from_euler("y", 5, degrees=True).as_matrix(), [0, 0, 0])
    fits = fit_objects([(1, [far_off, near_far_off, T_own]), (0, [T_own])], mask, camera, objects)
    fit = next(f for f in fits if f.object_index == 1)
    assert fit.start == 2 and fit.iou > 0.99


def test_every_distinct_start_is_fitted_not_only_the_best_overlapping(camera):
    # A plate with a tab on one corner. Its flipped twin (turned over about the long axis, the
    # tab on the wrong side) overlaps the silhouette better than a start 40 degrees off, but
    # only the latter's fit can reach the true pose.
    plate = trimesh.creation.box([0.16, 0.08, 0.012])
    tab = trimesh.creation.box([0.025, 0.02, 0.012])
    tab.apply_translation([0.06, 0.05, 0])
    m = build_model("plate", trimesh.util.concatenate([plate, tab]), "p")
    T_true = make_transform(Rotation.from_euler("xyz", [0.2, -0.15, 0.3]).as_matrix(), [0.01, 0.0, 0.45])
    own = make_transform(np.eye(3), -m.centre)
    observed = render_model_silhouette(m.vertices, m.faces, T_true, camera) > 0
    twin = T_true[:3, :3] @ Rotation.from_euler("x", 180, degrees=True).as_matrix()
    near = Rotation.from_rotvec(np.radians(40.0) * np.array([0.6, 0.8, 0.0])).as_matrix() @ T_true[:3, :3]
    poses = [make_transform(R, T_true[:3, 3]) @ own for R in (twin, near)]
    fit = MomentMatchedFit(m, observed, camera)
    assert fit.iou(fit.matched(poses[0] @ np.linalg.inv(own))) > fit.iou(fit.matched(poses[1] @ np.linalg.inv(own)))
    best = fit_objects([(0, poses)], observed, camera, [m])[0]
    assert best.start == 1 and best.iou > 0.97
    only_best_start = fit_objects([(0, poses)], observed, camera, [m], params=VerifyParams(fits_per_object=1))[0]
    assert only_best_start.start == 0 and only_best_start.iou < best.iou - 0.03


def test_stray_blobs_do_not_count_against_the_fit(look_alikes, camera):
    objects, db = look_alikes
    rec = SingleViewRecognizer(db, RecognizerParams(verify=VerifyParams(cost_ratio=1e9)), objects)
    rng = np.random.default_rng(4)
    renderer = SceneRenderer(camera)
    scene = next(s for s in (renderer.render(objects[1], random_pose(rng, camera), rng) for _ in range(50))
                 if len(SingleViewRecognizer(db).recognize(s.image, camera).objects) > 1)
    image = scene.image.copy()
    ys, xs = np.nonzero(scene.mask)
    # A 60-pixel blob in the corner farthest from the object, in the object's own colour.
    corner = (20 if ys.mean() > camera.height / 2 else camera.height - 80,
              20 if xs.mean() > camera.width / 2 else camera.width - 80)
    image[corner[0]:corner[0] + 60, corner[1]:corner[1] + 60] = np.median(image[ys, xs], axis=0)
    r = rec.recognize(image, camera)
    assert r.contour.mask[corner[0] + 30, corner[1] + 30]  # the blob is segmented ...
    assert r.verified and r.candidates[0].iou > 0.95  # ... but not fitted


def test_an_image_of_another_size_than_the_camera_is_refused(look_alikes, camera):
    _, db = look_alikes
    with pytest.raises(ImageError, match="320x240"):
        SingleViewRecognizer(db).recognize(np.zeros((240, 320, 3), np.uint8), camera)


def test_a_missing_mesh_only_stops_the_views_that_need_it(look_alikes, camera):
    objects, _ = look_alikes
    cone = build_model("cone", make_primitive("cone", radius=0.05, height=0.12), "p")
    three = [*objects, cone]
    db = build_database(three, view_sphere_for_count(80), BuildSettings(chi=0.5, clusters=5), progress=False)
    params = RecognizerParams(verify=VerifyParams(cost_ratio=1e9))
    quick, full = SingleViewRecognizer(db, params), SingleViewRecognizer(db, full_search_params(params))
    with_cone = SingleViewRecognizer(db, params, three)
    without_cone = SingleViewRecognizer(db, params, [*objects, None])
    rng = np.random.default_rng(0)
    renderer = SceneRenderer(camera)
    counts = {"stopped": 0, "quick set verified": 0, "full set verified": 0}
    for _ in range(6):
        for m in three:
            image = renderer.render(m, random_pose(rng, camera), rng).image
            a, b = with_cone.recognize(image, camera), without_cone.recognize(image, camera)
            if not a.verified:
                assert not b.verified
                continue
            quick_leaders = list(dict.fromkeys(quick.recognize(image, camera).objects))[:5]
            full_set = full.recognize(image, camera).objects
            if "cone" in quick_leaders:  # the view needs the cone's fit: ranked by descriptors
                assert not b.verified
                counts["stopped"] += 1
            elif "cone" in list(dict.fromkeys(full_set))[:5]:  # only the full search needs it
                assert b.verified and sorted(b.objects) == sorted(quick.recognize(image, camera).objects)
                counts["quick set verified"] += 1
            else:
                assert b.verified and b.objects == a.objects and sorted(b.objects) == sorted(full_set)
                counts["full set verified"] += 1
    assert counts["stopped"] >= 1 and counts["full set verified"] + counts["quick set verified"] >= 3, counts


def test_models_must_match_the_database(look_alikes):
    objects, db = look_alikes
    with pytest.raises(ConfigError, match="database's objects"):
        SingleViewRecognizer(db, models=objects[::-1])


def test_verify_parameters_are_checked():
    params = RecognizerParams.from_dict({"verify": {"objects": 3, "cost_ratio": 2.0}})
    assert params.verify.objects == 3 and params.verify.cost_ratio == 2.0
    assert RecognizerParams.from_dict({"verify": False}).verify == VerifyParams(enabled=False)
    with pytest.raises(ConfigError, match="tie_iou"):
        RecognizerParams.from_dict({"verify": {"tie_iou": 1.5}})
    with pytest.raises(ConfigError, match="distinct_deg"):
        RecognizerParams.from_dict({"verify": {"distinct_deg": -1}})
    with pytest.raises(ConfigError, match="cost_ratio"):
        RecognizerParams.from_dict({"verify": {"cost_ratio": 0.5}})
    with pytest.raises(ConfigError, match="verify"):
        RecognizerParams.from_dict({"verify": {"tries": 3}})
    with pytest.raises(ConfigError, match="max_renders"):
        RecognizerParams.from_dict({"verify": {"max_renders": 0}})


def test_undistorted_mask_follows_the_lens(camera):
    mask = np.zeros((camera.height, camera.width), np.uint8)
    mask[40:120, 40:140] = 1  # near a corner, where barrel distortion moves pixels most
    assert undistorted_mask(mask, camera).sum() == mask.sum()
    lens = CameraIntrinsics(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy,
                            "plumb_bob", (-0.3, 0.1, 0.0, 0.0, 0.0))
    flat = undistorted_mask(mask, lens)
    assert flat.dtype == bool and flat.any()
    assert abs(int(flat.sum()) - int(mask.sum())) > 0.05 * mask.sum()


def test_cli_verifies_by_default_and_warns_when_meshes_are_gone(tmp_path, capsys):
    trimesh.creation.box(extents=[0.1, 0.1, 0.1]).export(tmp_path / "cube.stl")
    trimesh.creation.box(extents=[0.1, 0.1, 0.12]).export(tmp_path / "box.stl")
    db = tmp_path / "db.npz"
    assert main(["build-db", "--views", "80", "--chi", "0.5", "--quiet", "--out", str(db),
                 str(tmp_path / "cube.stl"), str(tmp_path / "box.stl")]) == 0
    assert main(["render-scenes", str(tmp_path / "cube.stl"), str(tmp_path / "box.stl"), "--out",
                 str(tmp_path / "scenes"), "--count", "8", "--seed", "5"]) == 0
    images = sorted(str(p) for p in (tmp_path / "scenes").glob("*.png"))
    args = ["recognize", "--db", str(db), "--camera-info", str(tmp_path / "scenes" / "camera_info.yaml"), *images]
    capsys.readouterr()

    def run(*extra):
        assert main([*args, *extra]) == 0
        out = capsys.readouterr()
        return [json.loads(s) for s in out.out.splitlines()], out.err

    lines, err = run()
    assert err == "" and any(line["verified"] for line in lines)
    assert all(line["candidates"][0]["iou"] is not None for line in lines if line["verified"])
    lines, _ = run("--max-renders", "30")
    assert any(line["verified"] for line in lines)
    assert main([*args, "--max-renders", "0"]) == 2
    lines, _ = run("--no-verify")
    assert not any(line["verified"] for line in lines)
    (tmp_path / "box.stl").unlink()
    lines, err = run()
    assert "warning" in err and "without verification" in err and err.count("\n") == 1
    assert not any(line["verified"] for line in lines) and len(lines) == len(images)


def test_silhouette_moments_are_the_whole_frames():
    # Taken inside the bounding box for speed: they must equal OpenCV's over the whole frame.
    rng = np.random.default_rng(0)
    for _ in range(20):
        mask = np.zeros((120, 160), np.uint8)
        r, c = rng.integers(0, 100), rng.integers(0, 140)
        mask[r : r + rng.integers(1, 30), c : c + rng.integers(1, 30)] = 1
        mask[rng.integers(0, 120, 10), rng.integers(0, 160, 10)] = 1
        m = cv2.moments(mask, binaryImage=True)
        area, centroid = silhouette_moments(mask.astype(bool))
        assert area == m["m00"]
        assert np.allclose(centroid, [m["m10"] / area, m["m01"] / area])
    assert silhouette_moments(np.zeros((8, 8), np.uint8))[0] == 0
    for dtype in (np.float32, np.int32, np.int64):  # any nonzero value is the silhouette
        assert silhouette_moments((mask * 7).astype(dtype))[0] == silhouette_moments(mask)[0]


def test_large_meshes_are_fitted_on_their_copies_and_ranked_by_their_own_overlaps(camera):
    # Two rough 20k-face look-alikes (a ball, and the ball 12 % longer): the searches render the
    # decimated copies, and every overlap reported is the full mesh's at the fitted pose.
    rng = np.random.default_rng(5)
    ball = trimesh.creation.icosphere(5, 0.05)
    ball.vertices += ball.vertex_normals * rng.normal(0, 1e-4, (len(ball.vertices), 1))
    long_ball = ball.copy()
    long_ball.vertices[:, 2] *= 1.12
    objects = [build_model("ball", ball, "p"), build_model("long_ball", long_ball, "p")]
    assert all(m.silhouette_mesh.search_mesh is not m.silhouette_mesh for m in objects)
    truth = make_transform(Rotation.from_euler("xyz", [50, 20, 10], degrees=True).as_matrix(), [0.02, 0.01, 0.45])
    mask = render_model_silhouette(objects[1].vertices, objects[1].faces, truth, camera) > 0
    nudge = make_transform(Rotation.from_rotvec([0.1, -0.05, 0.0]).as_matrix(), [0.004, 0.0, 0.01])
    fits = fit_objects([(0, [nudge @ truth]), (1, [nudge @ truth])], mask, camera, objects)
    assert fits[0].object_index == 1 and fits[0].iou > 0.97
    for f in fits:
        m = objects[f.object_index]
        rendered = render_model_silhouette(m.vertices + m.centre, m.faces, f.T_cam_obj, camera) > 0
        assert f.iou == pytest.approx((rendered & mask).sum() / (rendered | mask).sum(), abs=1e-9)
    # The episode's final refinement reports the full mesh's overlaps too, and never loses ground.
    view = ObservedView(mask, camera, np.eye(4))
    T, before, after = refine_pose(objects[1].silhouette_mesh, nudge @ truth, [view], RefineParams())
    rendered = render_model_silhouette(objects[1].vertices, objects[1].faces, T, camera) > 0
    assert after >= before and after == pytest.approx((rendered & mask).sum() / (rendered | mask).sum(), abs=1e-9)
