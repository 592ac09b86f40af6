"""The desk-lamp shape prior: proportions, hinges, closed parts, motions, bounds, silhouettes."""

from __future__ import annotations

import inspect
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fd_active_recog.classes import parts as lamp
from fd_active_recog.classes.human import ORIGINS as HUMAN_ORIGINS
from fd_active_recog.classes.human import HumanPrior
from fd_active_recog.classes.parts import (
    JOINT_LIMITS,
    JOINT_MOVES,
    JOINTS,
    LINKS,
    PARAMETERS,
    PARTS,
    RANGES,
    JointAngles,
    LampPrior,
    Nod,
    Reach,
    dimensions,
    joint_angles,
    pose_from_latent,
    shape_from_vector,
    validate_shape,
)
from fd_active_recog.errors import ConfigError
from fd_active_recog.geometry.camera import CameraIntrinsics
from fd_active_recog.objects.render import rasterize_silhouette

unit = st.floats(0.0, 1.0, allow_nan=False)
shapes = st.fixed_dictionaries({}, optional={name: unit for name in PARAMETERS})
phases = st.floats(0.0, 1.0, allow_nan=False)
angles = st.builds(JointAngles, *(st.floats(*JOINT_LIMITS[j], allow_nan=False) for j in JOINTS))
poses = st.one_of(st.none(), angles, st.builds(Nod, phases), st.builds(Reach, phases))
FAST = settings(max_examples=25, deadline=None)
CORNERS = [shape_from_vector(x) for x in itertools.product([0.0, 1.0], repeat=len(PARAMETERS))]


@pytest.fixture(scope="module")
def prior():
    return LampPrior()


# Which link carries which part, and which links each joint moves, written out independently.
CARRIES = {
    "base": ("base", "post", "shoulder_hub"),
    "lower_arm": ("lower_arm", "elbow_hub"),
    "upper_arm": ("upper_arm", "wrist_hub"),
    "head": ("shade",),
}
MOVES = {"shoulder": ("lower_arm", "upper_arm", "head"), "elbow": ("upper_arm", "head"), "head": ("head",)}


def part_vertices(prior, v, link):
    """The vertices of every part carried by a link."""
    return np.concatenate([v[prior.part_vertices[name]] for name in CARRIES[link]])


def test_the_parts_and_links_are_as_documented():
    assert LINKS == tuple(CARRIES)
    assert PARTS == {name: link for link, names in CARRIES.items() for name in names}
    assert JOINT_MOVES == MOVES


# Shape ---------------------------------------------------------------------------------------------


def test_proportions_map_linearly_onto_the_documented_ranges():
    assert set(RANGES) == set(PARAMETERS) and len(PARAMETERS) == 6
    for name, (lo, hi) in RANGES.items():
        assert dimensions({name: 0.0})[name] == lo
        assert dimensions({name: 1.0})[name] == hi
        assert dimensions({name: 0.25})[name] == pytest.approx(lo + 0.25 * (hi - lo))
        assert dimensions()[name] == pytest.approx((lo + hi) / 2.0)  # unnamed ones at 0.5


@FAST
@given(shapes, poses)
def test_the_mesh_has_the_shapes_dimensions(prior, shape, pose):
    d = dimensions(shape)
    v = prior.vertices(shape, pose, "rig")
    base = v[prior.part_vertices["base"]]
    assert np.ptp(base[:, 0]) / 2.0 == pytest.approx(d["base_radius"])
    assert base[:, 2].min() == 0.0 and base[:, 2].max() == pytest.approx(lamp.BASE_THICKNESS)
    j = prior.joint_positions(shape, pose)
    assert j["shoulder"] == pytest.approx([0.0, 0.0, lamp.BASE_THICKNESS + d["post_height"]])
    assert np.linalg.norm(j["elbow"] - j["shoulder"]) == pytest.approx(d["lower_arm"])
    assert np.linalg.norm(j["wrist"] - j["elbow"]) == pytest.approx(d["upper_arm"])
    assert np.linalg.norm(j["mouth"] - j["wrist"]) == pytest.approx(d["head_depth"])
    for hub, hinge in (("shoulder_hub", "shoulder"), ("elbow_hub", "elbow"), ("wrist_hub", "wrist")):
        h = v[prior.part_vertices[hub]]
        assert (h.min(axis=0) + h.max(axis=0))[1:] / 2.0 == pytest.approx(j[hinge][1:], abs=1e-9), hub
        assert h[:, 0].min() == pytest.approx(-lamp.HUB_HALF_LENGTH) and h[:, 0].max() == pytest.approx(
            lamp.HUB_HALF_LENGTH
        )
        assert np.linalg.norm(h[:, 1:] - j[hinge][1:], axis=1).max() == pytest.approx(lamp.HUB_RADIUS), hub
    post = v[prior.part_vertices["post"]]
    assert np.linalg.norm(post[:, :2], axis=1).max() == pytest.approx(lamp.POST_RADIUS)
    assert post[:, 2].max() == pytest.approx(j["shoulder"][2])
    shade = v[prior.part_vertices["shade"]]
    axis = (j["mouth"] - j["wrist"]) / d["head_depth"]
    along = (shade - j["wrist"]) @ axis
    assert along.min() == pytest.approx(0.0, abs=1e-12) and along.max() == pytest.approx(d["head_depth"])
    rim = np.linalg.norm(shade[along > d["head_depth"] - 1e-9] - j["mouth"], axis=1)
    assert rim.max() == pytest.approx(d["head_radius"])  # the mouth's rim, centred on the mouth


def test_shape_validation_raises_config_errors(prior):
    for bad in (
        {"arm": 0.5},
        {"lower_arm": 1.01},
        {"upper_arm": -0.1},
        {"head_radius": math.nan},
        {"base_radius": True},
        {"post_height": "0.5"},
        [0.5] * 6,
        {"gender": 0.5},
    ):
        with pytest.raises(ConfigError):
            validate_shape(bad)
        with pytest.raises(ConfigError):
            prior.mesh(bad)
    with pytest.raises(ConfigError, match="6 entries"):
        shape_from_vector([0.5] * 5)
    assert validate_shape({"lower_arm": np.float32(1.0), "head_depth": 0}) == {
        **{name: 0.5 for name in PARAMETERS},
        "lower_arm": 1.0,
        "head_depth": 0.0,
    }
    assert shape_from_vector(np.arange(6) / 5.0) == dict(zip(PARAMETERS, np.arange(6) / 5.0, strict=True))


def test_pose_validation_raises_config_errors(prior):
    for joint in JOINTS:
        lo, hi = JOINT_LIMITS[joint]
        JointAngles(**{joint: lo})
        JointAngles(**{joint: hi})
        for bad in (lo - 1e-6, hi + 1e-6, math.nan, math.inf, "1", None):
            with pytest.raises(ConfigError):
                JointAngles(**{joint: bad})
    for family in (Nod, Reach):
        for bad in (-0.01, 1.01, math.nan, "0.5", True):
            with pytest.raises(ConfigError):
                family(bad)
    with pytest.raises(ConfigError, match="unknown lamp pose family"):
        pose_from_latent("walk")
    with pytest.raises(ConfigError):
        pose_from_latent("nod", 2.0)
    with pytest.raises(ConfigError):
        joint_angles("rest")
    with pytest.raises(ConfigError):
        prior.mesh(None, {"shoulder": 0.1})
    with pytest.raises(ConfigError, match="origin"):
        prior.vertices(None, None, "floor")


# Closed parts and bounds -------------------------------------------------------------------------------


@FAST
@given(shapes, poses)
def test_every_part_is_closed_and_outward(prior, shape, pose):
    meshes = prior.parts(shape, pose, "rig")
    assert list(meshes) == list(PARTS)
    for name, part in meshes.items():
        assert part.is_watertight, name
        assert part.is_winding_consistent, name
        assert part.volume > 0.0, name  # wound outward
    whole = prior.mesh(shape, pose, "rig")
    assert whole.is_watertight
    assert whole.volume == pytest.approx(sum(p.volume for p in meshes.values()))


@settings(max_examples=60, deadline=None)
@given(shapes, poses)
def test_the_mesh_lies_in_the_documented_box(prior, shape, pose):
    lo, hi = prior.bounds(shape)
    v = prior.vertices(shape, pose, "rig")
    assert np.all(v >= lo - 1e-12) and np.all(v <= hi + 1e-12)


def test_the_box_is_reached_in_the_stretched_poses(prior):
    # Not vacuous: straight up and straight forward the lamp falls short of its box only by the
    # shade's rim (the box allows for it at any head angle).
    for shape in CORNERS[::7]:
        d = dimensions(shape)
        slack = math.hypot(d["head_depth"], d["head_radius"]) - d["head_depth"]
        lo, hi = prior.bounds(shape)
        up = prior.vertices(shape, JointAngles(0.0, 0.0, 0.0), "rig")
        forward = prior.vertices(shape, JointAngles(math.pi / 2, 0.0, 0.0), "rig")
        assert hi[2] - up[:, 2].max() == pytest.approx(slack)
        assert forward[:, 1].min() - lo[1] == pytest.approx(slack)
        assert np.ptp(up[:, 0]) / 2.0 == pytest.approx(hi[0])


@settings(max_examples=40, deadline=None)
@given(shapes, st.sampled_from(["nod", "reach"]), phases)
def test_the_motions_stay_above_the_table(prior, shape, family, phase):
    v = prior.vertices(shape, pose_from_latent(family, phase), "rig")
    assert v[:, 2].min() == 0.0  # the base's underside
    moving = np.concatenate([part_vertices(prior, v, link) for link in LINKS[1:]])
    assert moving[:, 2].min() > lamp.BASE_THICKNESS


def test_the_motions_stay_above_the_table_at_the_corners_of_the_shape_space(prior):
    for shape, family, phase in itertools.product(CORNERS, ["nod", "reach"], np.linspace(0.0, 1.0, 21)):
        v = prior.vertices(shape, pose_from_latent(family, phase), "rig")
        assert v[prior.part_vertices["lower_arm"].start :, 2].min() > lamp.BASE_THICKNESS


def test_the_lamp_is_desk_sized(prior):
    heights = [np.ptp(prior.vertices(shape)[:, 2]) for shape in CORNERS]
    assert 0.2 < min(heights) and max(heights) < 0.5
    assert min(heights) < 0.25 and max(heights) > 0.4  # the proportions matter


# Shape against pose ------------------------------------------------------------------------------------


@FAST
@given(shapes, st.one_of(st.none(), st.builds(Nod, phases), st.builds(Reach, phases)), unit, unit)
def test_a_longer_lower_arm_reaches_higher_at_the_same_pose(prior, shape, pose, a, b):
    a, b = sorted((a, b))
    if b - a < 1e-3:
        return
    top = [prior.vertices({**shape, "lower_arm": x}, pose)[:, 2].max() for x in (a, b)]
    elbow = [prior.joint_positions({**shape, "lower_arm": x}, pose)["elbow"][2] for x in (a, b)]
    assert top[1] > top[0]
    assert elbow[1] > elbow[0]


@FAST
@given(shapes, st.one_of(st.none(), st.builds(Nod, phases), st.builds(Reach, phases)), unit, unit)
def test_a_longer_upper_arm_reaches_further_forward_at_the_same_pose(prior, shape, pose, a, b):
    a, b = sorted((a, b))
    if b - a < 1e-3:
        return
    front = []
    for x in (a, b):
        v = prior.vertices({**shape, "upper_arm": x}, pose, "rig")
        front.append(min(part_vertices(prior, v, link)[:, 1].min() for link in ("upper_arm", "head")))
    assert front[1] < front[0]  # the lamp faces -y


def test_the_pose_changes_the_silhouette_more_than_nothing(prior):
    rest = prior.vertices({}, None, "rig")
    for pose in (Nod(0.25), Nod(0.75), Reach(0.5)):
        assert np.abs(prior.vertices({}, pose, "rig") - rest).max() > 0.03


# Motions ------------------------------------------------------------------------------------------------


@FAST
@given(shapes, st.sampled_from([Nod, Reach]))
def test_phase_zero_and_one_give_the_same_mesh(prior, shape, family):
    zero = prior.vertices(shape, family(0.0))
    assert np.array_equal(zero, prior.vertices(shape, family(1.0)))
    assert np.array_equal(zero, prior.vertices(shape, None))  # both start from the rest pose
    assert not np.allclose(zero, prior.vertices(shape, family(0.5 if family is Reach else 0.25)))


@FAST
@given(phases)
def test_the_motions_are_periodic_and_smooth(phase):
    for motion in (lamp.nod, lamp.reach):
        a = motion(phase).as_array()
        # One cycle: a phase and its mirror or shift agree as the formulas say.
        later = motion(min(phase + 1e-6, 1.0)).as_array()
        assert np.abs(later - a).max() < 1e-4
    nod, mirror = lamp.nod(phase).as_array(), lamp.nod(1.0 - phase).as_array()
    rest = JointAngles().as_array()
    assert nod - rest == pytest.approx(rest - mirror, abs=1e-9)  # odd about the rest pose
    assert lamp.reach(phase).as_array() == pytest.approx(lamp.reach(1.0 - phase).as_array(), abs=1e-9)  # even


def test_nod_and_reach_follow_their_definitions():
    rest = JointAngles()
    down = lamp.nod(0.25)
    assert down.shoulder == rest.shoulder
    assert down.elbow == pytest.approx(rest.elbow + lamp.NOD_ELBOW)
    assert down.head == pytest.approx(rest.head + lamp.NOD_HEAD)
    full = lamp.reach(0.5)
    assert (full.shoulder, full.elbow) == pytest.approx((lamp.REACH_SHOULDER, lamp.REACH_ELBOW))
    for phase in np.linspace(0.0, 1.0, 11):
        a = lamp.reach(phase)
        assert a.shoulder + a.elbow + a.head == pytest.approx(rest.shoulder + rest.elbow + rest.head)  # aim kept
    assert pose_from_latent("rest") is None
    assert pose_from_latent("nod", 0.3) == Nod(0.3) and pose_from_latent("reach", 0.3) == Reach(0.3)


@FAST
@given(shapes)
def test_reach_extends_the_arm_forward(prior, shape):
    rest = prior.joint_positions(shape, None)
    full = prior.joint_positions(shape, Reach(0.5))
    assert full["wrist"][1] < rest["wrist"][1] - 0.05  # further forward (-y)
    assert np.linalg.norm(full["wrist"] - full["shoulder"]) > np.linalg.norm(rest["wrist"] - rest["shoulder"])


# Kinematics ---------------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(shapes, angles, st.sampled_from(JOINTS), st.floats(0.05, 1.0))
def test_a_joint_moves_only_the_links_after_it(prior, shape, pose, joint, step):
    lo, hi = JOINT_LIMITS[joint]
    value = getattr(pose, joint)
    new = value + step if value + step <= hi else value - step
    moved = JointAngles(**{**{j: getattr(pose, j) for j in JOINTS}, joint: new})
    before, after = prior.vertices(shape, pose, "rig"), prior.vertices(shape, moved, "rig")
    for link in LINKS:
        a, b = part_vertices(prior, before, link), part_vertices(prior, after, link)
        if link in MOVES[joint]:
            assert np.abs(a - b).max() > 1e-3, link
            # Rigidly: distances within the link are kept.
            idx = np.arange(0, len(a), 7)
            da = np.linalg.norm(a[idx, None] - a[None, idx], axis=-1)
            db = np.linalg.norm(b[idx, None] - b[None, idx], axis=-1)
            assert np.abs(da - db).max() < 1e-12, link
        else:
            assert np.array_equal(a, b), link
    # The joint itself stays where it is.
    hinge = {"shoulder": "shoulder", "elbow": "elbow", "head": "wrist"}[joint]
    assert np.array_equal(prior.joint_positions(shape, pose)[hinge], prior.joint_positions(shape, moved)[hinge])


def test_positive_angles_turn_the_links_forward(prior):
    up = prior.joint_positions({}, JointAngles(0.0, 0.0, 0.0))
    assert up["elbow"][:2] == pytest.approx([0.0, 0.0]) and up["mouth"][:2] == pytest.approx([0.0, 0.0])
    lean = prior.joint_positions({}, JointAngles(0.3, 0.0, 0.0))
    assert lean["elbow"][1] < 0.0 and lean["elbow"][0] == 0.0
    bend = prior.joint_positions({}, JointAngles(0.0, math.pi / 2, 0.0))
    assert bend["wrist"][1] == pytest.approx(-dimensions()["upper_arm"])
    assert bend["wrist"][2] == pytest.approx(bend["elbow"][2])


# Output -------------------------------------------------------------------------------------------------


@FAST
@given(shapes, poses)
def test_origins_place_the_lamp_as_the_human_prior_does(prior, shape, pose):
    rig = prior.vertices(shape, pose, "rig")
    feet = prior.vertices(shape, pose)  # the default, as HumanPrior's
    centre = prior.vertices(shape, pose, "centre")
    lo, hi = feet.min(axis=0), feet.max(axis=0)
    assert (lo + hi)[:2] == pytest.approx([0.0, 0.0], abs=1e-12) and lo[2] == pytest.approx(0.0, abs=1e-12)
    assert (centre.min(axis=0) + centre.max(axis=0)) == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert np.ptp(feet - rig, axis=0) == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)  # a translation
    assert rig[prior.part_vertices["base"]].mean(axis=0)[:2] == pytest.approx([0.0, 0.0], abs=1e-12)


def test_the_interface_mirrors_the_human_prior():
    assert lamp.ORIGINS == HUMAN_ORIGINS
    for method in ("mesh", "vertices", "joint_positions", "posed_matrices"):
        human = list(inspect.signature(getattr(HumanPrior, method)).parameters)
        assert list(inspect.signature(getattr(LampPrior, method)).parameters) == human, method
    assert list(inspect.signature(lamp.pose_from_latent).parameters) == ["family", "phase"]
    mesh = lamp.lamp_mesh({"lower_arm": 0.2}, Nod(0.1))
    assert lamp.default_prior() is lamp.default_prior()
    assert np.array_equal(mesh.vertices, LampPrior().vertices({"lower_arm": 0.2}, Nod(0.1)))


@FAST
@given(shapes, poses)
def test_meshes_are_deterministic_and_share_one_face_array(prior, shape, pose):
    other = LampPrior()
    a, b = prior.mesh(shape, pose), other.mesh(shape, pose)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert np.array_equal(prior.vertices(shape, pose), prior.vertices(shape, pose))
    assert prior.faces is prior.faces and not prior.faces.flags.writeable
    assert np.array_equal(a.faces, prior.mesh({}, None).faces)
    assert np.all(np.isfinite(a.vertices))


def test_the_rasteriser_draws_the_union_of_the_overlapping_parts(prior):
    # The mesh concatenates closed parts that overlap; its silhouette must be their union's,
    # with closed=True (front faces only) as well as without.
    cam = CameraIntrinsics(width=96, height=96, fx=150.0, fy=150.0, cx=48.0, cy=48.0)
    rng = np.random.default_rng(3)
    for shape, pose in [({}, None), ({"head_radius": 1.0}, Nod(0.25)), (CORNERS[-1], Reach(0.5))]:
        v = prior.vertices(shape, pose, "centre")
        for _ in range(4):
            axis = rng.normal(size=3)
            angle = rng.uniform(0.0, math.pi)
            k = axis / np.linalg.norm(axis)
            kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            r = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx
            cam_v = v @ r.T + [0.0, 0.0, 1.6]
            union = np.zeros((cam.height, cam.width), bool)
            for name in PARTS:
                vs, fs = prior.part_vertices[name], prior.part_faces[name]
                union |= rasterize_silhouette(cam_v[vs], prior.faces[fs] - vs.start, cam, closed=True).astype(bool)
            assert union.sum() > 100
            for closed in (True, False):
                whole = rasterize_silhouette(cam_v, prior.faces, cam, closed=closed).astype(bool)
                assert np.array_equal(whole, union), (shape, pose, closed)
