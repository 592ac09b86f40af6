"""build-db --depth: depth signatures stored beside the silhouettes, the file format, the depth cue."""

import json

import numpy as np
import pytest
import trimesh

from fd_active_recog.active.cue import Hypothesis, View
from fd_active_recog.depth.cue import DepthCue
from fd_active_recog.depth.icp import IcpParams, SurfaceSamples, icp_point_to_plane
from fd_active_recog.depth.views import DepthSettings
from fd_active_recog.errors import DatabaseError
from fd_active_recog.geometry.camera import intrinsics_for_fov
from fd_active_recog.geometry.frames import make_transform
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import build_model
from fd_active_recog.objects.render import render_model_depth
from fd_active_recog.silhouette.database import build_database, load_database

CAMERA = intrinsics_for_fov(320, 240, 60.0)
DEPTH = DepthSettings(descriptors=("fpfh", "vfh", "cvfh"))


@pytest.fixture(scope="module")
def depth_db(tmp_path_factory):
    meshes = {"brick": trimesh.creation.box((0.12, 0.07, 0.04)), "ball": trimesh.creation.icosphere(3, radius=0.045),
              "can": trimesh.creation.cylinder(0.035, 0.11, sections=32)}
    models = [build_model(name, m, name) for name, m in meshes.items()]
    db = build_database(models, view_sphere_for_count(42), progress=False, depth=DEPTH)
    path = tmp_path_factory.mktemp("depthdb") / "db.npz"
    db.save(path)
    return path, models


def test_depth_signatures_sit_beside_every_silhouette_row(depth_db):
    path, _ = depth_db
    db = load_database(path)
    assert db.depth is not None and db.manifest["format_version"] == 2
    for d in DEPTH.descriptors:
        rows = db.depth.rows[d]
        assert set(rows) == set(range(len(db.view_object)))  # every row has depth
        assert np.all(np.diff(rows) >= 0)
    assert len(db.depth.rows["cvfh"]) >= len(db.view_object)  # CVFH: one or more per view


def test_an_old_format_file_is_refused_with_a_rebuild_hint(depth_db, tmp_path):
    path, _ = depth_db
    with np.load(path) as npz:
        arrays = dict(npz)
    manifest = json.loads(arrays["manifest"].tobytes())
    manifest["format_version"] = 1
    arrays["manifest"] = np.frombuffer(json.dumps(manifest).encode(), np.uint8)
    np.savez(tmp_path / "old.npz", **arrays)
    with pytest.raises(DatabaseError, match="version 1.*rebuild"):
        load_database(tmp_path / "old.npz")


def test_damaged_depth_arrays_are_refused(depth_db, tmp_path):
    path, _ = depth_db
    with np.load(path) as npz:
        arrays = dict(npz)
    arrays["depth_cvfh_row"] = arrays["depth_cvfh_row"][::-1].copy()
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(DatabaseError, match="depth_cvfh_row"):
        load_database(tmp_path / "bad.npz")
    del arrays["depth_vfh"]
    np.savez(tmp_path / "missing.npz", **arrays)
    with pytest.raises(DatabaseError, match="depth_vfh"):
        load_database(tmp_path / "missing.npz")


def _view(model, R, distance=0.4):
    T = make_transform(R, [0.01, -0.01, distance])
    return View(np.zeros((CAMERA.height, CAMERA.width, 3), np.uint8), CAMERA, np.eye(4), None,
                render_model_depth(model.vertices, model.faces, T, CAMERA)), T


def test_depth_alone_tells_the_objects_apart_and_scores_the_truth_best(depth_db):
    path, models = depth_db
    db = load_database(path)
    cue = DepthCue(db, models)
    from scipy.spatial.transform import Rotation

    right = 0
    for seed in range(4):
        R = Rotation.random(random_state=seed).as_matrix()
        for o, model in enumerate(models):
            view, T = _view(model, R)
            proposal = cue.propose(view)
            truth = Hypothesis(o, model.name, R, T[:3, 3])
            others = [Hypothesis(k, m.name, R, T[:3, 3]) for k, m in enumerate(models) if k != o]
            cost = cue.score([truth, *others], proposal.evidence)
            if proposal.candidates[0].object == model.name:
                right += 1
                assert cost[0] < cost[1:].min()
    # A can seen end-on is a flat disc, as a brick's face is: one view of depth alone can miss.
    assert right >= 11


def test_depth_cue_reports_bad_depth_as_a_flag(depth_db):
    path, models = depth_db
    cue = DepthCue(load_database(path), models)
    blank = np.zeros((CAMERA.height, CAMERA.width, 3), np.uint8)
    assert cue.propose(View(blank, CAMERA, np.eye(4))).flags == {"no_depth": True}
    for bad in (np.full((240, 320), np.nan, np.float32), np.zeros((240, 320), np.float32),
                np.ones((10, 10), np.float32)):
        p = cue.propose(View(blank, CAMERA, np.eye(4), None, bad))
        assert p.evidence is None and p.flags["depth_unusable"] and p.candidates == []


def test_pair_energy_is_symmetric_and_zero_between_a_hypothesis_and_itself(depth_db):
    path, models = depth_db
    cue = DepthCue(load_database(path), models)
    hyps = [Hypothesis(k, m.name, np.eye(3), np.zeros(3)) for k, m in enumerate(models)]
    dirs = view_sphere_for_count(42).directions
    E = cue.pair_energy(hyps, dirs)
    assert E.shape == (3, 3, 42)
    assert np.allclose(E, np.transpose(E, (1, 0, 2)))
    assert np.allclose(E[np.arange(3), np.arange(3)], 0)
    assert E[0, 1].max() > 0


def test_icp_recovers_a_perturbed_pose(depth_db):
    _, models = depth_db
    model = models[0]
    from scipy.spatial.transform import Rotation

    R = Rotation.random(random_state=4).as_matrix()
    view, T = _view(model, R)
    ev = DepthCue(load_database(depth_db[0]), models).observe(view)
    dR = Rotation.from_rotvec([0.04, -0.03, 0.02]).as_matrix()
    T0 = make_transform(dR @ R, T[:3, 3] + [0.006, -0.004, 0.008])
    samples = SurfaceSamples.of(model.vertices, model.faces, 6000)
    T1, before, after = icp_point_to_plane(samples, ev.points_world, T0, IcpParams(max_pair_distance=0.03))
    assert after < before
    assert np.linalg.norm(T1[:3, 3] - T[:3, 3]) < 0.5 * np.linalg.norm(T0[:3, 3] - T[:3, 3])


def test_depth_tells_a_part_from_its_smaller_copy_which_no_silhouette_can(tmp_path):
    big = trimesh.creation.box((0.12, 0.07, 0.04))
    small = big.copy()
    small.apply_scale(0.8)
    models = [build_model("part", big, "part"), build_model("part_small", small, "part_small")]
    # 162 views: at 42 a box's neighbouring views differ too much in visible size for the test.
    db = build_database(models, view_sphere_for_count(162), progress=False, workers=2, depth=DEPTH)
    cue = DepthCue(db, models)
    from scipy.spatial.transform import Rotation

    for seed in range(3):
        R = Rotation.random(random_state=seed).as_matrix()
        for o, model in enumerate(models):
            # The smaller part nearer the camera makes the same silhouette as the larger one.
            view, T = _view(model, R, distance=0.4 * (0.8 if o else 1.0))
            ev = cue.observe(view)
            cost = cue.score([Hypothesis(k, m.name, R, T[:3, 3]) for k, m in enumerate(models)], ev)
            assert np.argmin(cost) == o and abs(cost[0] - cost[1]) > 1
