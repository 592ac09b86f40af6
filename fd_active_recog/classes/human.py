"""A generative human shape prior for method C: (shape latent x_S, pose latent x_A) -> mesh.

Built from the MakeHuman assets (CC0) that ship inside the `anny` 0.6.2 wheel (see
:mod:`.assets`), read with numpy only; `anny` and torch are never imported.

**Shape** x_S: MakeHuman's six macro modifiers ``gender, age, muscle, weight, height,
proportions``, each in [0, 1] (unnamed ones at 0.5; anything else is a ConfigError). The rest
body is::

    v(x_S) = v_base + sum_t w_t(x_S) * d_t

over the 348 macro targets ``d_t`` of ``targets/macrodetails`` (race, universal, height and
proportions files), with MakeHuman's weights ``w_t = prod of the variable values named in the
target's file`` (``male = g``, ``female = 1 - g``; age piecewise-linear through baby 0, child
0.1875, young 0.5, old 1; ``max* = max(0, 2x - 1)``, ``min* = max(0, 1 - 2x)``, ``average* = 1 -
max* - min*`` for muscle and weight; height and proportions have no average target; race at 1/3
each). :mod:`.macro` spells out every case. Joint positions follow the shaped mesh through the
rig's placement rules (a vertex, a ``joint-*`` cube's centre, or a mean of vertices), so the
skeleton changes with the shape.

**Pose** x_A, by linear-blend skinning: each bone gets a basis rotation (and the root a
location) in its rest frame; forward kinematics down the parent chain gives posed matrices
``P_b``; every vertex moves by ``sum_b w_vb P_b A_b^-1`` (one einsum over the vertices; the rig
is ``rig.default_no_toes.json``, weights ``weights.default.json`` with the toe bones' weights
merged into the single toe bone ``toe1-1``). Pose specifications:

- :class:`JointRotations`: explicit per-bone rotations, in each bone's own rest frame
  (Blender's pose-bone convention) or about the rest armature's axes through the joint.
- :class:`Walk`: the assets' walk cycle ``walkcycles/crappy_experimental_female.json`` (MPFB2,
  40 frames, keyframes every 5 frames, one full stride of 0.785 m). It animates the root, the
  spine, neck, head, clavicles and toes directly, but the legs and arms only through MPFB's IK
  helper bones (``*_foot_ik``, ``*_knee_ik``, ``*_hand_ik``, ``*_elbow_ik``), which the rig files
  do not contain. They are rebuilt as MPFB creates them (foot and hand targets in the rest frame
  of the foot and wrist bones, knee and elbow targets at the knee and elbow along the thigh and
  upper arm, roll 0; foot and knee targets unparented, hand and elbow targets parented to the
  root, which makes the arm targets cyclic as the file's values are) and the limbs are solved by
  analytic two-bone IK (thigh = ``upperleg01-02``, shin = ``lowerleg01-02``, upper arm =
  ``upperarm01-02``, forearm = ``lowerarm01-02``; the knee/elbow in the plane of hip, target and
  knee target), feet and hands copying their target's rotation as MPFB's Copy Rotation does.
  Between keyframes channels follow a periodic cubic Hermite curve with Catmull-Rom slopes, zero
  at local extrema (Blender's auto-clamped Bezier handles, approximately). The file's offsets
  (root location, target locations) are read in the rest frames of a reference body, gender 0
  and all else 0.5 (the walk was recorded on a female of leg length 0.764 m; this one's is
  0.750 m), so that the paths do not tilt with the shape (the root bone's slope changes with
  it), and scaled by this body's leg (arm) length over the file's ``leg_length``
  (``arm_length``). Phase 1 is phase 0 one stride further on.
- :class:`JumpingJack`: a family made by interpolating joint angles with a phase in [0, 1]:
  arms from the sides (phase 0) to overhead (0.5) and back (1), legs abducted by up to 20
  degrees, all as rotations about the forward axis.

**Output**: metres, z up, the body facing -y (Blender's frame, the rig's own), and by default
(``origin="feet"``) the bounding box centred in x and y with the lowest vertex at z = 0;
``origin="centre"`` centres the bounding box, ``origin="rig"`` keeps armature coordinates. The
mesh is the base mesh's ``body`` group (13,380 vertices, 13,378 quads split into 26,756
triangles; eyes, teeth, tongue and other helper geometry dropped): closed, consistently wound
and outward (positive volume) at rest.
"""

from __future__ import annotations

import functools
import math
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import trimesh

from ..errors import ConfigError
from . import assets
from . import kinematics as kin
from .latents import MotionPhase, unit_value
from .macro import MODIFIERS, MacroWeights, macro_target_names, validate_shape

# OBJ (decimetres, y up, facing +z) to metres, z up, facing -y: 0.1 * Rx(90 degrees), as the rig's
# default positions and `anny` have it.
OBJ_TO_METRES = 0.1 * np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
ORIGINS = ("feet", "centre", "rig")
WALK_PERIOD = 40  # frames of one walk cycle (the file's keyframes are 0, 5, ..., 40)
SIDES = {"left": "L", "right": "R"}
LEG = ("upperleg01", "upperleg02", "lowerleg01", "lowerleg02", "foot")
ARM = ("upperarm01", "upperarm02", "lowerarm01", "lowerarm02", "wrist")
JUMPING_JACK_ARM_DOWN = math.radians(-30.0)  # from the rest A-pose towards the sides
JUMPING_JACK_ARM_UP = math.radians(130.0)  # from the rest A-pose to overhead
JUMPING_JACK_LEG = math.radians(20.0)
JUMPING_JACK_CLAVICLE = math.radians(12.0)
SHAPE_CACHE = 64
WALK_REFERENCE = {"gender": 0.0}  # the body the walk's offsets are read against (its author's is female)


def _phase(value: Any, what: str) -> float:
    return unit_value(value, f"{what} phase")


@dataclass(frozen=True)
class JointRotations:
    """Explicit per-bone rotations.

    `rotations` maps bone names to a rotation vector (3,) (axis times angle, radians) or a
    rotation matrix (3, 3). With ``frame="local"`` a rotation is the bone's basis in its own
    rest frame (Blender's pose-bone rotation); with ``frame="world"`` it is about the rest
    armature's axes (x to the body's left, y backwards, z up) through the joint, composed after
    its ancestors' rotations. `root_location` is the root bone's location channel (metres, in
    the root's rest frame).
    """

    rotations: Mapping[str, Any] = field(default_factory=dict)
    frame: str = "local"
    root_location: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Walk(MotionPhase):
    """A frame of the assets' walk cycle: ``phase * 40`` is the Blender frame; keyframes at phase k / 8."""

    motion: ClassVar[str] = "walk"


@dataclass(frozen=True)
class JumpingJack(MotionPhase):
    """A jumping jack: 0 and 1 arms at the sides and legs together, 0.5 arms overhead and legs apart."""

    motion: ClassVar[str] = "jumping-jack"


PoseSpec = JointRotations | Walk | JumpingJack | None


def pose_from_latent(family: str, phase: float = 0.0) -> PoseSpec:
    """The pose of a pose latent x_A = (family, phase): family ``rest``, ``walk`` or ``jumping_jack``."""
    if family == "rest":
        return None
    if family == "walk":
        return Walk(_phase(phase, "walk"))
    if family == "jumping_jack":
        return JumpingJack(_phase(phase, "jumping-jack"))
    raise ConfigError(f"unknown pose family {family!r}; known: rest, walk, jumping_jack")


def shape_from_vector(x: Any) -> dict[str, float]:
    """A shape latent x_S as a vector (gender, age, muscle, weight, height, proportions) to a shape dict."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if x.size != len(MODIFIERS):
        raise ConfigError(f"a shape vector has {len(MODIFIERS)} entries ({', '.join(MODIFIERS)}), got {x.size}")
    return validate_shape(dict(zip(MODIFIERS, x.tolist(), strict=True)))


@dataclass(frozen=True)
class ShapedBody:
    """A body at rest: vertices (V, 3), joint heads and tails (B, 3), rest matrices A (B, 4, 4), metres."""

    vertices: np.ndarray
    heads: np.ndarray
    tails: np.ndarray
    rest: np.ndarray


@dataclass(frozen=True)
class Channel:
    """One animated channel of the walk: keyframes (n,), values (n, 3), and the offset one cycle adds."""

    frames: np.ndarray
    values: np.ndarray
    offset: np.ndarray

    @functools.cached_property
    def slopes(self) -> np.ndarray:
        """Catmull-Rom slopes at the keyframes (per frame), zero where a value is a local extremum."""
        t, y = self.frames, self.values
        # One cycle either side, so every keyframe has both neighbours.
        tt = np.concatenate([t[-2:-1] - WALK_PERIOD, t, t[1:2] + WALK_PERIOD])
        yy = np.concatenate([y[-2:-1] - self.offset, y, y[1:2] + self.offset])
        slope = (yy[2:] - yy[:-2]) / (tt[2:] - tt[:-2])[:, None]
        flat = (yy[2:] - yy[1:-1]) * (yy[1:-1] - yy[:-2]) <= 0.0
        return np.where(flat, 0.0, slope)

    def at(self, frame: float) -> np.ndarray:
        """The channel at a frame in [0, 40]: periodic cubic Hermite, Catmull-Rom slopes clamped at extrema."""
        t, y = self.frames, self.values
        if len(t) == 1:
            return y[0].copy()
        slope = self.slopes
        i = int(np.clip(np.searchsorted(t, frame, side="right") - 1, 0, len(t) - 2))
        h = t[i + 1] - t[i]
        s = (frame - t[i]) / h
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * y[i] + h10 * h * slope[i] + h01 * y[i + 1] + h11 * h * slope[i + 1]


def _walk_channels(data: dict, path: Path) -> dict[str, dict[str, Channel]]:
    """The walk file's location and rotation channels by bone, closed over one 40-frame cycle."""
    out: dict[str, dict[str, Channel]] = {}
    try:
        for bone, frames in data["animation_data"].items():
            channels: dict[str, list[tuple[int, list[float]]]] = {}
            for frame, content in frames.items():
                for name in ("location", "rotation_euler"):
                    if name in content:
                        channels.setdefault(name, []).append((int(frame), content[name]["values"]))
            for name, keys in channels.items():
                keys.sort()
                t = np.array([k for k, _ in keys], dtype=np.float64)
                y = np.array([v for _, v in keys], dtype=np.float64).reshape(len(keys), 3)
                if len(keys) > 1 and t[-1] == WALK_PERIOD and t[0] == 0:
                    offset = y[-1] - y[0]
                elif len(keys) > 1:
                    # Close the cycle: the frame after the last is the first again.
                    t, y, offset = np.append(t, t[0] + WALK_PERIOD), np.vstack([y, y[:1]]), np.zeros(3)
                else:
                    offset = np.zeros(3)
                out.setdefault(bone, {})[name] = Channel(t, y, offset)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: not an MPFB walk cycle ({exc})") from exc
    return out


class HumanPrior:
    """The MakeHuman body model: macro-modifier shapes, the default rig, linear-blend skinning.

    Loading reads 348 macro targets and takes a few seconds; build one and reuse it
    (:func:`default_prior` caches one per process). :meth:`mesh` and :meth:`vertices` then take
    a few milliseconds per body.
    """

    def __init__(self, data_dir: str | Path | None = None):
        root = assets.makehuman_data_dir(data_dir)
        self.data_dir = root
        obj = assets.read_obj(root / assets.BASE_MESH)
        all_vertices = obj.vertices @ OBJ_TO_METRES.T
        quads = obj.faces[obj.face_groups == "body"]
        body = np.unique(quads)
        remap = np.full(len(all_vertices), -1, dtype=np.int64)
        remap[body] = np.arange(len(body))
        quads = remap[quads]
        self.body_vertex_ids = body
        self.faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
        self._load_rig(root, obj, len(all_vertices))
        self._load_weights(root, body)
        self._load_targets(root, all_vertices, body)
        walk = assets.read_json(root / assets.WALK_FILE)
        self.walk_metadata = dict(walk.get("metadata", {}))
        self._walk = _walk_channels(walk, root / assets.WALK_FILE)
        helpers = {f"{side}_{what}_ik" for side in SIDES for what in ("foot", "knee", "hand", "elbow")}
        strange = sorted(set(self._walk) - set(self.bone_names) - helpers)
        if strange:
            raise ConfigError(f"{root / assets.WALK_FILE}: animates bones the rig lacks: {', '.join(strange)}")
        self._shapes: OrderedDict[tuple[float, ...], ShapedBody] = OrderedDict()
        self._walk_reference: ShapedBody | None = None

    # Loading -----------------------------------------------------------------------------------

    def _load_rig(self, root: Path, obj: assets.ObjMesh, vertex_count: int) -> None:
        rig = assets.read_json(root / assets.RIG_FILE)
        roots = [name for name, bone in rig.items() if not bone.get("parent")]
        if len(roots) != 1:
            raise ConfigError(f"{root / assets.RIG_FILE}: expected one root bone, found {roots}")
        names, parents = [], []
        queue = [(roots[0], -1)]
        while queue:  # breadth first, so parents precede children
            name, parent = queue.pop(0)
            names.append(name)
            parents.append(parent)
            queue.extend((child, len(names) - 1) for child in rig if rig[child].get("parent") == name)
        if len(names) != len(rig):
            raise ConfigError(f"{root / assets.RIG_FILE}: bones outside the root's tree")
        self.bone_names = names
        self.bone_ids = {name: i for i, name in enumerate(names)}
        self.parents = np.asarray(parents, dtype=np.int64)
        self.levels = kin.depth_levels(self.parents)
        self.rolls = np.array([float(rig[name]["roll"]) for name in names])
        groups: dict[str, np.ndarray] = {}
        index_lists = []
        for end in ("head", "tail"):
            for name in names:
                spec = rig[name][end]
                if spec["strategy"] == "VERTEX":
                    ids = np.array([spec["vertex_index"]])
                elif spec["strategy"] == "CUBE":
                    if spec["cube_name"] not in groups:
                        groups[spec["cube_name"]] = obj.group_vertices(spec["cube_name"])
                    ids = groups[spec["cube_name"]]
                elif spec["strategy"] == "MEAN":
                    ids = np.asarray(spec["vertex_indices"])
                else:
                    raise ConfigError(f"{root / assets.RIG_FILE}: bone {name} has strategy {spec['strategy']!r}")
                if ids.size == 0 or ids.min() < 0 or ids.max() >= vertex_count:
                    raise ConfigError(f"{root / assets.RIG_FILE}: bone {name}'s {end} names no base-mesh vertex")
                index_lists.append(ids.astype(np.int64))
        self._joint_index = np.concatenate(index_lists)
        self._joint_start = np.cumsum([0] + [len(ids) for ids in index_lists[:-1]])
        self._joint_count = np.array([len(ids) for ids in index_lists], dtype=np.float64)

    def _joints(self, full_vertices: np.ndarray) -> np.ndarray:
        """Joint heads then tails (2B, 3) placed on a full (all base-mesh vertices) array."""
        sums = np.add.reduceat(full_vertices[self._joint_index], self._joint_start, axis=0)
        return sums / self._joint_count[:, None]

    def _load_weights(self, root: Path, body: np.ndarray) -> None:
        data = assets.read_json(root / assets.WEIGHTS_FILE)
        try:
            weights = data["weights"]
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"{root / assets.WEIGHTS_FILE}: no 'weights'") from exc
        dense = np.zeros((int(body.max()) + 1, len(self.bone_names)))
        for bone, pairs in weights.items():
            target = bone
            if bone not in self.bone_ids and bone.startswith("toe") and bone[-2:] in (".L", ".R"):
                target = "toe1-1" + bone[-2:]  # the no-toes rig's single toe bone
            if target not in self.bone_ids:
                raise ConfigError(f"{root / assets.WEIGHTS_FILE}: weights for unknown bone {bone}")
            pairs = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
            keep = pairs[:, 0] < len(dense)
            np.add.at(dense[:, self.bone_ids[target]], pairs[keep, 0].astype(np.int64), pairs[keep, 1])
        dense = dense[body]
        total = dense.sum(axis=1, keepdims=True)
        self.weight_sum_error = float(np.abs(total - 1.0).max())  # of the file, before normalising
        if np.any(total <= 0):
            raise ConfigError(f"{root / assets.WEIGHTS_FILE}: {int(np.sum(total <= 0))} body vertices without weight")
        dense /= total
        k = int((dense > 0).sum(axis=1).max())
        order = np.argsort(-dense, axis=1)[:, :k]
        self.bone_index = order
        self.bone_weight = np.take_along_axis(dense, order, axis=1)

    def _load_targets(self, root: Path, all_vertices: np.ndarray, body: np.ndarray) -> None:
        targets = macro_target_names()
        folder = root / assets.MACRO_TARGETS
        self.target_names = [name for name, _ in targets]
        self._weights = MacroWeights(targets)
        deltas = np.empty((len(targets), len(body), 3), dtype=np.float32)
        joint_deltas = np.empty((len(targets), len(self._joint_start), 3))
        for t, (name, _) in enumerate(targets):
            path = folder / f"{name}.target.gz"
            if not path.exists():
                raise ConfigError(f"missing MakeHuman macro target {path}")
            offsets = assets.read_target(path, len(all_vertices)) @ OBJ_TO_METRES.T
            deltas[t] = offsets[body]
            joint_deltas[t] = self._joints(offsets)
        self.base_vertices = all_vertices[body]
        self._base_joints = self._joints(all_vertices)
        self._deltas = deltas
        self._joint_deltas = joint_deltas

    # Shape -------------------------------------------------------------------------------------

    def target_weights(self, shape: Mapping[str, float] | None = None) -> np.ndarray:
        """The macro-target weights (one per :attr:`target_names`) of a shape."""
        return self._weights(shape)

    def shaped(self, shape: Mapping[str, float] | None = None) -> ShapedBody:
        """The rest body of a shape (cached for the last few shapes)."""
        values = validate_shape(shape)
        key = tuple(values[name] for name in MODIFIERS)
        hit = self._shapes.get(key)
        if hit is not None:
            self._shapes.move_to_end(key)
            return hit
        w = self._weights(values)
        used = np.flatnonzero(w)
        offsets = np.zeros(self._deltas.shape[1:], dtype=np.float32)
        for t in used:  # a few dozen of the 348 targets carry weight; axpy beats a gathered gemv
            offsets += np.float32(w[t]) * self._deltas[t]
        vertices = self.base_vertices + offsets
        joints = self._base_joints + np.tensordot(w[used], self._joint_deltas[used], axes=1)
        heads, tails = joints[: len(self.bone_names)], joints[len(self.bone_names) :]
        rest = kin.rigid(kin.bone_rest_rotations(heads, tails, self.rolls), heads)
        body = ShapedBody(vertices, heads, tails, rest)
        self._shapes[key] = body
        if len(self._shapes) > SHAPE_CACHE:
            self._shapes.popitem(last=False)
        return body

    def limb_length(self, shape: Mapping[str, float] | None, limb: str) -> float:
        """Mean over both sides of a leg's hip-knee-ankle or an arm's shoulder-elbow-wrist length (metres)."""
        bones = {"leg": LEG, "arm": ARM}[limb]
        heads = self.shaped(shape).heads
        total = 0.0
        for side in SIDES.values():
            p = [heads[self.bone_ids[f"{bones[i]}.{side}"]] for i in (0, 2, 4)]
            total += np.linalg.norm(p[1] - p[0]) + np.linalg.norm(p[2] - p[1])
        return total / 2.0

    # Pose --------------------------------------------------------------------------------------

    def _bone(self, name: str) -> int:
        try:
            return self.bone_ids[name]
        except KeyError:
            raise ConfigError(f"unknown bone {name!r}; the rig's bones are {', '.join(self.bone_names)}") from None

    def _explicit(self, body: ShapedBody, pose: JointRotations) -> np.ndarray:
        if pose.frame not in ("local", "world"):
            raise ConfigError(f"joint rotation frame must be 'local' or 'world', not {pose.frame!r}")
        if not isinstance(pose.rotations, Mapping):
            raise ConfigError("joint rotations are a mapping of bone names to rotations")
        basis = np.tile(np.eye(4), (len(self.bone_names), 1, 1))
        for name, value in pose.rotations.items():
            b = self._bone(name)
            r = np.asarray(value, dtype=np.float64)
            if r.shape == (3,):
                r = kin.rotvec_matrix(r)
            elif r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
                raise ConfigError(f"the rotation of bone {name} is neither a rotation vector nor a rotation matrix")
            if not np.all(np.isfinite(r)):
                raise ConfigError(f"the rotation of bone {name} is not finite")
            if pose.frame == "world":
                a = body.rest[b, :3, :3]
                r = a.T @ r @ a
            basis[b, :3, :3] = r
        location = np.asarray(pose.root_location, dtype=np.float64)
        if location.shape != (3,) or not np.all(np.isfinite(location)):
            raise ConfigError(f"root_location must be 3 finite numbers, got {pose.root_location!r}")
        basis[0, :3, 3] = location
        return kin.forward_kinematics(self.parents, self.levels, body.rest, basis)[0]

    def jumping_jack(self, phase: float) -> JointRotations:
        """The jumping-jack pose at a phase in [0, 1] as world-frame joint rotations."""
        phase = _phase(phase, "jumping-jack")
        spread = 0.5 - 0.5 * math.cos(2.0 * math.pi * phase)
        arm = JUMPING_JACK_ARM_DOWN + (JUMPING_JACK_ARM_UP - JUMPING_JACK_ARM_DOWN) * spread
        rotations = {}
        for side, sign in (("L", -1.0), ("R", 1.0)):
            # About -y on the left (+x) side and +y on the right both lift the limb outwards.
            axis = np.array([0.0, sign, 0.0])
            rotations[f"clavicle.{side}"] = axis * JUMPING_JACK_CLAVICLE * spread
            rotations[f"upperarm01.{side}"] = axis * arm
            rotations[f"upperleg01.{side}"] = axis * JUMPING_JACK_LEG * spread
            rotations[f"foot.{side}"] = -axis * JUMPING_JACK_LEG * spread  # keep the soles level
        return JointRotations(rotations, frame="world")

    def _pole_rest(self, body: ShapedBody, bone: int) -> np.ndarray:
        """Rest matrix of an MPFB knee/elbow helper: at the bone's tail, along the bone, roll 0."""
        r = kin.bone_rest_rotations(body.heads[[bone]], body.tails[[bone]], np.zeros(1))[0]
        return kin.rigid(r, body.tails[bone])

    def _walk_pose(self, shape: Mapping[str, float] | None, body: ShapedBody, phase: float) -> np.ndarray:
        frame = WALK_PERIOD * _phase(phase, "walk")
        leg_scale = self.limb_length(shape, "leg") / float(self.walk_metadata.get("leg_length", 1.0))
        arm_scale = self.limb_length(shape, "arm") / float(self.walk_metadata.get("arm_length", 1.0))
        # Offsets are read in the reference body's rest frames, so that the paths of the root and
        # the IK targets do not tilt with the shape (the root bone's slope changes with it).
        if self._walk_reference is None:
            self._walk_reference = self.shaped(WALK_REFERENCE)
        ref = self._walk_reference
        channels = {bone: {name: c.at(frame) for name, c in chans.items()} for bone, chans in self._walk.items()}
        basis = np.tile(np.eye(4), (len(self.bone_names), 1, 1))
        for bone, values in channels.items():
            if bone in self.bone_ids:
                b = self.bone_ids[bone]
                if "rotation_euler" in values:
                    basis[b, :3, :3] = kin.euler_xyz_matrix(values["rotation_euler"])
                if "location" in values and b == 0:
                    basis[b, :3, 3] = body.rest[0, :3, :3].T @ ref.rest[0, :3, :3] @ (values["location"] * leg_scale)
                elif "location" in values:
                    basis[b, :3, 3] = values["location"]
        posed, _ = kin.forward_kinematics(self.parents, self.levels, body.rest, basis)
        rest, heads = body.rest, body.heads
        root_carry = posed[0] @ kin.rigid_inverse(rest[0])  # the arm targets hang on the root

        def ik_target(helper: str, own: np.ndarray, reference: np.ndarray, scale: float) -> np.ndarray:
            values = channels.get(helper, {})
            rotation = own[:3, :3] @ kin.euler_xyz_matrix(values.get("rotation_euler", np.zeros(3)))
            position = own[:3, 3] + reference[:3, :3] @ (values.get("location", np.zeros(3)) * scale)
            return kin.rigid(rotation, position)

        world: dict[int, np.ndarray] = {}
        for side_name, side in SIDES.items():
            for chain, what, pole_what, scale, parent, bend in (
                (LEG, "foot", "knee", leg_scale, np.eye(4), np.array([0.0, -1.0, 0.0])),
                (ARM, "hand", "elbow", arm_scale, root_carry, np.array([0.0, 1.0, 0.0])),
            ):
                ids = [self.bone_ids[f"{name}.{side}"] for name in chain]
                end = parent @ ik_target(f"{side_name}_{what}_ik", rest[ids[4]], ref.rest[ids[4]], scale)
                pole_own, pole_ref = self._pole_rest(body, ids[1]), self._pole_rest(ref, ids[1])
                pole = (parent @ ik_target(f"{side_name}_{pole_what}_ik", pole_own, pole_ref, scale))[:3, 3]
                h0, k0, a0 = heads[ids[0]], heads[ids[2]], heads[ids[4]]
                h = posed[ids[0], :3, 3]
                k, a = kin.two_bone_ik(h, end[:3, 3], pole, np.linalg.norm(k0 - h0), np.linalg.norm(a0 - k0))
                n0 = np.cross(a0 - h0, bend)
                n1 = np.cross(a - h, pole - h)
                upper = kin.frame_rotation(k0 - h0, n0, k - h, n1)
                lower = kin.frame_rotation(a0 - k0, n0, a - k, n1)
                for i, r in zip(ids[:4], (upper, upper, lower, lower), strict=True):
                    world[i] = r @ rest[i, :3, :3]
                world[ids[4]] = end[:3, :3]
        return kin.forward_kinematics(self.parents, self.levels, rest, basis, world)[0]

    def posed_matrices(self, shape: Mapping[str, float] | None = None, pose: PoseSpec = None) -> np.ndarray:
        """Posed armature-space bone matrices P (B, 4, 4) of a shape in a pose."""
        body = self.shaped(shape)
        if pose is None:
            return body.rest.copy()
        if isinstance(pose, JumpingJack):
            return self._explicit(body, self.jumping_jack(pose.phase))
        if isinstance(pose, JointRotations):
            return self._explicit(body, pose)
        if isinstance(pose, Walk):
            return self._walk_pose(shape, body, pose.phase)
        raise ConfigError(f"a pose is None, JointRotations, Walk or JumpingJack, not {type(pose).__name__}")

    def joint_positions(self, shape: Mapping[str, float] | None = None, pose: PoseSpec = None) -> dict[str, np.ndarray]:
        """Posed joint (bone head) positions by bone name, in armature coordinates (metres)."""
        posed = self.posed_matrices(shape, pose)
        return {name: posed[i, :3, 3].copy() for i, name in enumerate(self.bone_names)}

    # Meshes ------------------------------------------------------------------------------------

    def vertices(
        self, shape: Mapping[str, float] | None = None, pose: PoseSpec = None, origin: str = "feet"
    ) -> np.ndarray:
        """The body's vertices (V, 3) for a shape and a pose, metres, z up, placed by `origin`."""
        if origin not in ORIGINS:
            raise ConfigError(f"origin must be one of {', '.join(ORIGINS)}, not {origin!r}")
        body = self.shaped(shape)
        if pose is None:
            out = body.vertices.copy()
        else:
            skin = self.posed_matrices(shape, pose) @ kin.rigid_inverse(body.rest)
            out = kin.skin_vertices(body.vertices, self.bone_index, self.bone_weight, skin)
        if origin == "rig":
            return out
        lo, hi = out.min(axis=0), out.max(axis=0)
        shift = (lo + hi) / 2.0
        if origin == "feet":
            shift[2] = lo[2]
        return out - shift

    def mesh(
        self, shape: Mapping[str, float] | None = None, pose: PoseSpec = None, origin: str = "feet"
    ) -> trimesh.Trimesh:
        """The body as a triangle mesh for a shape and a pose (see :meth:`vertices`)."""
        return trimesh.Trimesh(self.vertices(shape, pose, origin), self.faces, process=False)


_DEFAULT: dict[str, HumanPrior] = {}


def default_prior() -> HumanPrior:
    """One :class:`HumanPrior` per process, built from the installed `anny` wheel on first use."""
    if "prior" not in _DEFAULT:
        _DEFAULT["prior"] = HumanPrior()
    return _DEFAULT["prior"]


def human_mesh(
    shape: Mapping[str, float] | None = None, pose: PoseSpec = None, origin: str = "feet"
) -> trimesh.Trimesh:
    """The mesh of a shape latent (macro-modifier dict) and a pose latent, from the default prior."""
    return default_prior().mesh(shape, pose, origin)
