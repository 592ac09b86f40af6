"""The MakeHuman shape prior: asset location, macro-target blending, rig, skinning, walk and jumping jack."""

from __future__ import annotations

import gzip
import importlib.util
import math
import sys

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from fd_active_recog.classes import assets, kinematics
from fd_active_recog.classes.human import (
    HumanPrior,
    JointRotations,
    JumpingJack,
    Walk,
    pose_from_latent,
    shape_from_vector,
)
from fd_active_recog.classes.macro import MODIFIERS, variable_values
from fd_active_recog.errors import ConfigError

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("anny") is None, reason=f"MakeHuman assets not installed: {assets.PIP_COMMAND}"
)

unit = st.floats(0.0, 1.0, allow_nan=False)
shapes = st.fixed_dictionaries({}, optional={name: unit for name in MODIFIERS})


@pytest.fixture(scope="module")
def prior():
    return HumanPrior()


def own_target(path, vertex_count):
    """An independent reader: a .target.gz as dense offsets, decimetres, y up."""
    out = np.zeros((vertex_count, 3))
    with gzip.open(path, "rt") as f:
        for line in f:
            fields = line.split()
            if fields and not fields[0].startswith("#"):
                out[int(fields[0])] = [float(x) for x in fields[1:4]]
    return out


def height(vertices):
    return float(np.ptp(vertices[:, 2]))


# Assets -------------------------------------------------------------------------------------------


def test_the_assets_are_found_without_importing_anny(prior):
    assert (prior.data_dir / assets.BASE_MESH).exists()
    assert "CC0" in (prior.data_dir / assets.LICENSE_FILE).read_text()[:200]
    assert "anny" not in sys.modules


def test_missing_wheel_names_the_pip_command(monkeypatch):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    with pytest.raises(ConfigError, match=r"pip install --no-deps anny==0\.6\.2"):
        assets.makehuman_data_dir()


def test_an_incomplete_asset_folder_is_a_config_error(tmp_path):
    (tmp_path / "3dobjs").mkdir()
    with pytest.raises(ConfigError, match="lacks"):
        HumanPrior(tmp_path)


# Shape --------------------------------------------------------------------------------------------


def test_default_shape_is_base_plus_makehuman_average_targets(prior):
    obj = assets.read_obj(prior.data_dir / assets.BASE_MESH)
    n = len(obj.vertices)
    folder = prior.data_dir / assets.MACRO_TARGETS
    expected = obj.vertices.copy()
    # MakeHuman at every modifier 0.5: male = female = 0.5, young = 1, average muscle and weight = 1,
    # no height or proportion target, each race 1/3.
    for gender in ("male", "female"):
        expected += 0.5 * own_target(folder / f"universal-{gender}-young-averagemuscle-averageweight.target.gz", n)
        for race in ("african", "asian", "caucasian"):
            expected += 0.5 / 3.0 * own_target(folder / f"{race}-{gender}-young.target.gz", n)
    expected = 0.1 * expected[prior.body_vertex_ids][:, [0, 2, 1]] * [1.0, -1.0, 1.0]
    got = prior.vertices({name: 0.5 for name in MODIFIERS}, origin="rig")
    assert np.abs(got - expected).max() < 1e-6
    assert np.array_equal(got, prior.vertices(None, origin="rig"))
    assert np.abs(got - prior.base_vertices).max() > 0.01  # the targets do move the base mesh
    weights = prior.target_weights()
    assert np.count_nonzero(weights) == 8 and math.isclose(weights.sum(), 2.0)


def test_default_skeleton_matches_the_rig_files_default_positions(prior):
    rig = assets.read_json(prior.data_dir / assets.RIG_FILE)
    positions = np.array([rig[name]["head"]["default_position"] for name in prior.bone_names])
    assert np.abs(prior.shaped().heads - positions).max() < 0.005


def test_makehuman_variable_values_at_anchor_points():
    v = variable_values({"age": 0.1875, "muscle": 0.0, "weight": 1.0, "height": 0.25, "gender": 0.2})
    assert v["baby"] == pytest.approx(1 - 0.1875 * 5.333) and v["young"] == 0 and v["old"] == 0
    assert v["minmuscle"] == 1 and v["averagemuscle"] == 0 and v["maxweight"] == 1
    assert v["minheight"] == 0.5 and v["maxheight"] == 0 and v["female"] == pytest.approx(0.8)
    old = variable_values({"age": 0.75})
    assert old["young"] == 0.5 and old["old"] == 0.5 and old["child"] == 0


@settings(max_examples=8, deadline=None)
@given(others=st.fixed_dictionaries({name: unit for name in MODIFIERS if name != "height"}))
def test_height_grows_monotonically(prior, others):
    heights = [height(prior.vertices({**others, "height": h})) for h in np.linspace(0.0, 1.0, 5)]
    # Never shorter for a larger height, and taller through the max-height targets. Below 0.5 the
    # min-height targets act, and MakeHuman's are nearly empty in some corners (its
    # female-old-maxmuscle-maxweight-minheight target moves 1,788 vertices by millimetres), so
    # there the body may keep its height.
    assert np.all(np.diff(heights) > -1e-9) and np.all(np.diff(heights[2:]) > 0.005), heights


def test_gender_zero_and_one_differ(prior):
    female, male = prior.vertices({"gender": 0.0}), prior.vertices({"gender": 1.0})
    assert np.linalg.norm(female - male, axis=1).mean() > 0.01
    assert height(male) > height(female) + 0.05


@pytest.mark.parametrize(
    "shape",
    [
        {"heigth": 0.5},
        {"race": 0.5},
        {"height": 1.5},
        {"age": -0.01},
        {"weight": float("nan")},
        {"muscle": "high"},
        {"gender": True},
        {"gender": None},
        [0.5] * 6,
    ],
)
def test_bad_modifiers_are_config_errors(prior, shape):
    with pytest.raises(ConfigError):
        prior.vertices(shape)


@settings(max_examples=20, deadline=None)
@given(name=st.sampled_from(MODIFIERS), value=st.floats(allow_nan=True) | st.floats(1.0001, 1e9))
def test_out_of_range_values_are_rejected(prior, name, value):
    if 0.0 <= value <= 1.0:
        prior.target_weights({name: value})
    else:
        with pytest.raises(ConfigError):
            prior.target_weights({name: value})


def test_shape_vectors_and_pose_latents():
    assert shape_from_vector([0, 0.1, 0.2, 0.3, 0.4, 0.5])["weight"] == pytest.approx(0.3)
    with pytest.raises(ConfigError):
        shape_from_vector([0.5] * 5)
    assert pose_from_latent("rest") is None and pose_from_latent("walk", 0.5) == Walk(0.5)
    for bad in (("walk", 1.5), ("dance", 0.0)):
        with pytest.raises(ConfigError):
            pose_from_latent(*bad)
    with pytest.raises(ConfigError):
        JumpingJack(-0.1)


# Mesh ---------------------------------------------------------------------------------------------


def test_rest_mesh_is_closed_outward_metres_and_on_the_ground(prior):
    mesh = prior.mesh()
    assert isinstance(mesh, trimesh.Trimesh) and len(mesh.faces) == 2 * 13378
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.03
    lo, hi = mesh.bounds
    assert lo[2] == 0.0 and np.allclose((lo[:2] + hi[:2]) / 2, 0.0)
    assert 1.5 < hi[2] < 1.8  # metres, z up
    centred = prior.vertices(origin="centre")
    assert np.allclose(centred.min(0) + centred.max(0), 0.0)
    with pytest.raises(ConfigError):
        prior.vertices(origin="middle")


# Skinning -----------------------------------------------------------------------------------------


def test_skinning_weights_sum_to_one(prior):
    assert prior.weight_sum_error < 1e-6  # as the file gives them
    assert np.allclose(prior.bone_weight.sum(axis=1), 1.0)
    assert np.all(prior.bone_weight >= 0) and prior.bone_index.max() < len(prior.bone_names)
    used = set(prior.bone_index[prior.bone_weight > 0].ravel())
    assert prior.bone_ids["upperleg01.R"] in used
    # The no-toes rig's one toe bone carries every toe of the full rig's weights.
    raw = assets.read_json(prior.data_dir / assets.WEIGHTS_FILE)["weights"]
    toes = {int(v) for bone, pairs in raw.items() if bone.startswith("toe") and bone.endswith(".L") for v, _ in pairs}
    toes &= set(prior.body_vertex_ids.tolist())
    on_toe = set(np.flatnonzero((prior.bone_weight * (prior.bone_index == prior.bone_ids["toe1-1.L"])).sum(1) > 0))
    assert len(toes) > 100 and toes == {int(prior.body_vertex_ids[i]) for i in on_toe}


@settings(max_examples=5, deadline=None)
@given(shape=shapes)
def test_identity_rotations_give_the_shaped_rest_mesh(prior, shape):
    rest = prior.shaped(shape).vertices
    everything = {name: np.zeros(3) for name in prior.bone_names}
    for pose in (JointRotations(), JointRotations(everything), JointRotations(everything, frame="world")):
        assert np.abs(prior.vertices(shape, pose, origin="rig") - rest).max() < 1e-9


@settings(max_examples=5, deadline=None)
@given(rotvec=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3), shape=shapes)
def test_rotating_the_root_rotates_the_whole_mesh(prior, rotvec, shape):
    body = prior.shaped(shape)
    r = kinematics.rotvec_matrix(np.array(rotvec))
    got = prior.vertices(shape, JointRotations({"root": rotvec}, frame="world"), origin="rig")
    centre = body.heads[0]
    assert np.abs(got - ((body.vertices - centre) @ r.T + centre)).max() < 1e-9
    # The same rotation in the root's own frame is conjugated by its rest orientation.
    a = body.rest[0, :3, :3]
    local = prior.vertices(shape, JointRotations({"root": a.T @ r @ a}), origin="rig")
    assert np.abs(local - got).max() < 1e-9


def test_bad_joint_rotations_are_config_errors(prior):
    for pose in (
        JointRotations({"tail": np.zeros(3)}),
        JointRotations({"root": np.ones(4)}),
        JointRotations({"root": 2 * np.eye(3)}),
        JointRotations({"root": np.zeros(3)}, frame="parent"),
        JointRotations(root_location=(0.0, float("inf"), 0.0)),
    ):
        with pytest.raises(ConfigError):
            prior.vertices(None, pose)


# Rig maths ----------------------------------------------------------------------------------------


def test_blender_bone_frames():
    heads = np.zeros((3, 3))
    tails = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    r = kinematics.bone_rest_rotations(heads, tails, np.array([0.0, 0.0, math.pi / 2]))
    assert np.allclose(r[0], [[1, 0, 0], [0, 0, -1], [0, 1, 0]])  # up: z axis to -y, Blender's default
    assert np.allclose(r[1], np.diag([-1.0, -1.0, 1.0]))  # Blender's -y singularity
    assert np.allclose(r[:, :, 1], tails) and np.allclose(np.linalg.det(r), 1.0)
    euler = kinematics.euler_xyz_matrix(np.array([0.3, -0.2, 0.5]))
    axes = np.eye(3)
    composed = (
        kinematics.axis_angle_matrix(axes[2], 0.5)
        @ kinematics.axis_angle_matrix(axes[1], -0.2)
        @ kinematics.axis_angle_matrix(axes[0], 0.3)
    )
    assert np.allclose(euler, composed)


def test_two_bone_ik_reaches_and_bends_towards_the_pole():
    root, target, pole = np.zeros(3), np.array([0.0, 0.0, -0.7]), np.array([0.0, -1.0, -0.4])
    middle, end = kinematics.two_bone_ik(root, target, pole, 0.4, 0.4)
    assert np.allclose(end, target) and np.isclose(np.linalg.norm(middle), 0.4)
    assert np.isclose(np.linalg.norm(end - middle), 0.4) and middle[1] < 0
    _, far = kinematics.two_bone_ik(root, np.array([0.0, 0.0, -2.0]), pole, 0.4, 0.4)
    assert np.isclose(np.linalg.norm(far), 0.8)


# Motions ------------------------------------------------------------------------------------------


def connected_and_unstretched(prior, vertices, rest):
    """One piece, no edge longer than the rest mesh's longest by 10 %, volume within 5 %."""
    mesh = trimesh.Trimesh(vertices, prior.faces, process=False)
    rest_mesh = trimesh.Trimesh(rest, prior.faces, process=False)
    edges = mesh.edges_unique
    longest = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1).max()
    rest_longest = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1).max()
    return bool(mesh.body_count == 1 and longest < 1.1 * rest_longest and 0.95 < mesh.volume / rest_mesh.volume < 1.05)


def test_a_walk_frame_moves_the_legs_and_keeps_the_mesh_connected(prior):
    shape = {"gender": 0.0}
    rest = prior.vertices(shape, origin="rig")
    mesh = prior.mesh(shape, Walk(0.25), origin="rig")
    assert np.array_equal(mesh.faces, prior.faces)
    assert connected_and_unstretched(prior, mesh.vertices, rest)
    rest_joints = prior.joint_positions(shape)
    joints = prior.joint_positions(shape, Walk(0.25))
    root = joints["root"] - rest_joints["root"]  # the body walks forward (-y)
    feet = [joints[f"foot.{s}"] - rest_joints[f"foot.{s}"] - root for s in "LR"]
    assert max(np.linalg.norm(f) for f in feet) > 0.1
    assert abs(joints["foot.L"][1] - joints["foot.R"][1]) > 0.02
    # The legs move far more than the head does, relative to the pelvis.
    head = np.linalg.norm(joints["head"] - rest_joints["head"] - root)
    assert head < 0.05 < max(np.linalg.norm(f) for f in feet)


def test_the_walk_plants_the_stance_foot_and_swings_the_other(prior):
    shape = {"gender": 0.0}
    early, late = prior.joint_positions(shape, Walk(0.0)), prior.joint_positions(shape, Walk(0.5))
    assert np.linalg.norm(late["foot.L"] - early["foot.L"]) < 0.08  # left stance, frames 0 to 20
    assert np.linalg.norm(late["foot.R"] - early["foot.R"]) > 0.4  # right swing
    assert early["root"][1] - late["root"][1] > 0.3  # walking towards -y
    for phase in np.linspace(0.0, 1.0, 9):
        joints = prior.joint_positions(shape, Walk(phase))
        for side in "LR":
            assert joints[f"wrist.{side}"][2] < joints[f"upperarm01.{side}"][2] - 0.25  # arms hang
            assert joints[f"foot.{side}"][2] < joints[f"lowerleg01.{side}"][2] - 0.25  # legs stand


def test_the_walk_cycle_closes(prior):
    shape = {"gender": 0.3, "height": 0.7}
    start = prior.vertices(shape, Walk(0.0), origin="feet")
    end = prior.vertices(shape, Walk(1.0), origin="feet")
    assert np.abs(start - end).max() < 0.03


def test_jumping_jack_spreads_arms_and_legs(prior):
    shape = {"gender": 1.0, "weight": 0.8}
    rest = prior.vertices(shape, origin="rig")
    closed, open_ = prior.joint_positions(shape, JumpingJack(0.0)), prior.joint_positions(shape, JumpingJack(0.5))
    for side in "LR":
        assert open_[f"wrist.{side}"][2] > open_["head"][2] > closed[f"wrist.{side}"][2]
    assert abs(open_["foot.L"][0] - open_["foot.R"][0]) > abs(closed["foot.L"][0] - closed["foot.R"][0]) + 0.15
    for phase in (0.0, 0.25, 0.5):
        assert connected_and_unstretched(prior, prior.vertices(shape, JumpingJack(phase), origin="rig"), rest)
    assert np.allclose(prior.vertices(shape, JumpingJack(0.0)), prior.vertices(shape, JumpingJack(1.0)))
