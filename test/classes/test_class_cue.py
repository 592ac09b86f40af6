"""Method C as the engine's class cue: body poses from a fit, costs and energies of class
hypotheses, whole episodes through the engine, and views that show no body."""

import cv2
import numpy as np
import pytest
from class_gallery import GALLERY
from hypothesis import given, settings
from hypothesis import strategies as st

from fd_active_recog.active.cue import Hypothesis, View
from fd_active_recog.active.engine import Engine, EpisodeParams
from fd_active_recog.active.nbv import Reachability, camera_pose
from fd_active_recog.classes.cue import ClassCue, body_in_world, class_posterior, image_silhouette
from fd_active_recog.errors import FdError
from fd_active_recog.geometry.camera import intrinsics_for_fov
from fd_active_recog.geometry.frames import make_transform, rot_z
from fd_active_recog.objects.silhouette_mesh import SilhouetteMesh
from fd_active_recog.silhouette.contour import SegmentationParams

CAMERA = intrinsics_for_fov(640, 480, 60.0)
REACH = Reachability(elevation_min_deg=-15.0, elevation_max_deg=35.0, distance=4.0)


def angle_deg(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1))))


def box_vertices(size=(0.5, 0.3, 1.7)) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    box = trimesh.creation.box(extents=size)
    return np.asarray(box.vertices), np.asarray(box.faces)


@settings(max_examples=25, deadline=None)
@given(st.floats(0, 2 * np.pi), st.floats(-0.25, 0.6), st.floats(-np.pi, np.pi),
       st.floats(-0.4, 0.4), st.floats(-0.3, 0.3))
def test_a_fit_direction_and_the_silhouette_place_the_body(azimuth, elevation, yaw, dx, dy):
    """Seen from the fit's direction, the upright body's pose in the world is the one that made the
    view: the orientation within a degree, the centre within the weak-perspective depth error."""
    v, f = box_vertices()
    body = SilhouetteMesh.of(v, f, closed=True)
    R = rot_z(yaw)
    centre = np.array([dx, dy, 0.85])
    T_world_body = make_transform(R, centre)
    d_world = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    # The camera looks at a point beside the body: the body sits off the optical axis.
    T_world_cam = camera_pose(centre + [0.3, -0.2, 0.1], d_world, 4.0)
    T_cam_body = np.linalg.inv(T_world_cam) @ T_world_body
    mask = body.render(T_cam_body, CAMERA).full()
    d_body = R.T @ (T_world_cam[:3, 3] - centre)
    d_body /= np.linalg.norm(d_body)
    T = body_in_world(mask, CAMERA, T_world_cam, v, d_body)
    # Upright, turned by the fit's azimuth: the orientation is the scene's but for the small error
    # of the centre's direction (the box centre is not quite the centre's image).
    assert angle_deg(T[:3, :3], R) < 1.0 and np.allclose(T[:3, :3] @ [0, 0, 1], [0, 0, 1])
    cam = T_world_cam[:3, 3]
    true_range, got_range = np.linalg.norm(centre - cam), np.linalg.norm(T[:3, 3] - cam)
    assert abs(got_range - true_range) < 0.1 * true_range
    ray_true, ray_got = (centre - cam) / true_range, (T[:3, 3] - cam) / got_range
    assert np.degrees(np.arccos(np.clip(ray_true @ ray_got, -1, 1))) < 1.2  # the box centre, as below
    known = body_in_world(mask, CAMERA, T_world_cam, v, d_body, distance=float(true_range))
    # The box centre of a perspective silhouette is not quite the centre's image: 2 % of the range.
    assert np.linalg.norm(known[:3, 3] - centre) < 0.02 * true_range


def test_an_image_silhouette_has_its_edge_at_half_contrast():
    v, f = box_vertices((0.4, 0.4, 1.2))
    body = SilhouetteMesh.of(v, f, closed=True)
    mask = body.render(np.linalg.inv(camera_pose(np.zeros(3), np.array([0.6, -0.7, 0.4]), 3.0)), CAMERA).full()
    two_level = np.where(mask, 40, 220).astype(np.uint8)
    got, flags = image_silhouette(two_level)
    assert np.array_equal(got != 0, mask) and not flags["no_object"]
    # A grey method scores the background at its grey level, not 0: halfway is between the two.
    grey = np.where(mask, 200, 100).astype(np.uint8)
    got, _ = image_silhouette(grey, SegmentationParams(method="otsu"))
    assert np.array_equal(got != 0, mask)
    # An anti-aliased edge (the image at 4x, area-averaged down): the area within a pixel's rim.
    big = body.render(np.linalg.inv(camera_pose(np.zeros(3), np.array([0.6, -0.7, 0.4]), 3.0)),
                      intrinsics_for_fov(2560, 1920, 60.0)).full()
    smooth = cv2.resize(np.where(big, 40.0, 220.0).astype(np.float32), (640, 480), interpolation=cv2.INTER_AREA)
    got, _ = image_silhouette(np.round(smooth).astype(np.uint8))
    true_area = big.sum() / 16.0
    perimeter = cv2.arcLength(cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                               cv2.CHAIN_APPROX_NONE)[0][0], True)
    assert abs(int((got != 0).sum()) - true_area) < 0.25 * perimeter
    assert image_silhouette(np.full((480, 640), 220, np.uint8))[0] is None


@pytest.fixture(scope="module")
def cue(class_model_dir):
    from fd_active_recog.classes.recognizer import ClassRecognizer
    from fd_active_recog.classes.training import load_class_model

    return ClassCue(ClassRecognizer(load_class_model(class_model_dir)))


def scene(name: str, motion: str, phase: float, yaw: float):
    from fd_active_recog.classes.priors import human_family

    fam = human_family()
    v = fam.prior.vertices(fam.validate(GALLERY[name]), fam.pose(motion, phase), origin="centre")
    centre = np.array([0.4, -0.3, 0.9])
    world = (v @ rot_z(yaw).T) + centre
    return SilhouetteMesh.of(world, fam.prior.faces, closed=True, weld=False), centre


def image(body, T_world_cam):
    return np.where(body.render(np.linalg.inv(T_world_cam), CAMERA).full(), 40, 220).astype(np.uint8)


def test_the_proposing_view_scores_its_hypotheses_as_the_recognizer_ranks_them(cue):
    body, centre = scene("heavy_short", "walk", 0.35, 0.7)
    T = camera_pose(centre, np.array([0.2, -0.95, 0.25]), 4.0)
    view = View(image(body, T), CAMERA, T)
    proposal = cue.propose(view)
    assert proposal.evidence is not None and proposal.mask is not None
    assert [c.object for c in proposal.candidates] == proposal.objects  # one candidate per class
    hyps = []
    for c in proposal.candidates:
        Tw = T @ c.T_cam_obj
        hyps.append(Hypothesis(c.object_index, c.object, Tw[:3, :3], Tw[:3, 3], latent=c.latent))
    cost = cue.score(hyps, proposal.evidence)
    # -log posterior up to a constant: the ranking is the recognizer's, and the costs are finite.
    assert np.all(np.isfinite(cost)) and np.all(np.diff(cost) >= -1e-6)
    # The best hypothesis' body stands about where the scene's does.
    assert np.linalg.norm(hyps[0].centre_world - centre) < 0.4
    E = cue.pair_energy(hyps, np.array([[1.0, 0, 0], [0, 1.0, 0], [0.6, 0.6, 0.53]]))
    assert E.shape == (len(hyps), len(hyps), 3) and np.all(E >= 0)
    assert np.allclose(E, E.transpose(1, 0, 2)) and np.all(np.diagonal(E, axis1=0, axis2=1) == 0)
    with pytest.raises(FdError, match="latent"):
        cue.score([Hypothesis(0, "thin_tall", np.eye(3), centre)], proposal.evidence)
    posterior = class_posterior(hyps)
    assert posterior[0]["class"] == hyps[0].object and abs(sum(p["posterior"] for p in posterior) - 1) < 1e-5


def test_an_engine_episode_on_class_hypotheses_plans_views_and_answers_a_class(cue):
    body, centre = scene("child", "jumping_jack", 0.6, -1.1)
    engine = Engine(cue.catalogue(), [cue], EpisodeParams(max_views=3, min_views=2, reachability=REACH))
    T = camera_pose(centre, np.array([0.9, 0.3, 0.3]) / np.linalg.norm([0.9, 0.3, 0.3]), 4.0)
    first = engine.observe(image(body, T), CAMERA, T)
    assert first.hypotheses and "latent" in first.hypotheses[0]
    requested = engine.next_view()
    assert requested is not None  # min_views: a second view even when the first settles it
    d = requested[:3, 3] - engine.centre_estimate()
    assert np.degrees(np.arcsin(d[2] / np.linalg.norm(d))) <= 35.5  # within reach
    while requested is not None:
        engine.observe(image(body, requested), CAMERA, requested)
        requested = engine.next_view()
    result = engine.result()
    assert result.object in GALLERY and 2 <= result.views <= 3 and result.stop_reason is not None
    assert result.steps[0].plan is not None and result.steps[0].next_view is not None


def test_views_without_a_body_are_no_evidence(cue):
    engine = Engine(cue.catalogue(), [cue], EpisodeParams(max_views=2, reachability=REACH))
    T = camera_pose(np.zeros(3), np.array([1.0, 0, 0]), 4.0)
    step = engine.observe(np.full((480, 640), 220, np.uint8), CAMERA, T)
    assert step.flags["no_object"] and not step.hypotheses and engine.result().object is None
    cut = np.full((480, 640), 220, np.uint8)
    cut[200:480, 300:360] = 40  # a body cut by the image's bottom edge
    p = cue.propose(View(cut, CAMERA, T))
    assert p.evidence is None and p.flags["touches_border"] and not p.candidates
