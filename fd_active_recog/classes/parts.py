"""A generative mechanical-part prior for method C: (shape latent x_S, pose latent x_A) -> mesh.

The second shape family beside :mod:`.human`, with the same interface (:meth:`LampPrior.mesh`,
:meth:`LampPrior.vertices`, :meth:`LampPrior.joint_positions`, :func:`pose_from_latent`,
:func:`shape_from_vector`, :func:`default_prior`, origins ``feet``, ``centre`` and ``rig``), so
that the two priors are interchangeable. It is a **desk lamp**: a round base, a post, a lower
and an upper arm link and a conical shade, joined by three hinges whose axes are parallel to x.
Shape classes differ by their proportions, as bodies do, and the pose moves the silhouette a
lot, as a body's does. Built with numpy only from three unit primitives (trimesh's closed
cylinders), so a mesh takes a fraction of a millisecond.

**Shape** x_S: six proportions, each in [0, 1] (unnamed ones at 0.5; anything else is a
ConfigError), mapped linearly onto a physical range (metres), ``lo + x * (hi - lo)``:

===============  ==============  ====================================================
name             range (m)       what
===============  ==============  ====================================================
``base_radius``  0.050 - 0.110   radius of the base disc
``post_height``  0.010 - 0.080   post from the top of the base to the shoulder hinge
``lower_arm``    0.150 - 0.320   shoulder to elbow
``upper_arm``    0.100 - 0.240   elbow to wrist
``head_radius``  0.025 - 0.065   radius of the shade's mouth
``head_depth``   0.040 - 0.100   shade length, wrist to mouth
===============  ==============  ====================================================

Fixed: the base is 0.020 m thick (underside on z = 0, axis on z), the post 0.012 m in radius,
the arm links 0.007 m, the hinge hubs 0.013 m in radius and 0.036 m long (along x), and the
shade's narrow end is 0.4 of its mouth radius. At rest the lamp stands 0.21 - 0.46 m tall.

**Pose** x_A: three hinge angles (radians) about +x, each turning its link towards -y (the
lamp's front, as the human faces -y) when positive. The chain lies in the y-z plane::

    S = (0, 0, 0.020 + post_height)            shoulder hinge, fixed on the post
    d_k = (0, -sin a_k, cos a_k)               a_1 = shoulder, a_2 = a_1 + elbow, a_3 = a_2 + head
    E = S + lower_arm d_1,  W = E + upper_arm d_2,  mouth centre = W + head_depth d_3

so the shoulder angle is the lower arm's tilt from vertical, the elbow angle the upper arm's
bend from the lower arm's line and the head angle the shade's from the upper arm's; a link
moves only with the joints before it. Limits: shoulder in [-pi/2, pi/2], elbow in [0, 5 pi/6],
head in [-pi/2, pi]. Pose specifications:

- :class:`JointAngles`: explicit angles; the default is the rest pose (shoulder -0.25, elbow
  1.65, head 1.45: the lower arm leaning back, the upper arm reaching forward just above
  horizontal, the shade aimed down and slightly forward).
- :class:`Nod`: ``s = sin(2 pi phase)``; the elbow swings by ``0.3 s`` and the head tilts by
  ``-0.6 s`` about the rest pose (phase 0 and 1 are the rest pose, 0.25 the arm lowered with the
  shade aimed forward, 0.75 the arm raised with the shade aimed straight down).
- :class:`Reach`: ``s = (1 - cos(2 pi phase)) / 2``; the shoulder goes from -0.25 to 0.55 and
  the elbow from 1.65 to 1.0 (both arm joints extend, the wrist reaches forward), while the head
  keeps the shade's aim (a_3 constant). Phase 0 and 1 are the rest pose, 0.5 the full reach.

Both motions keep every shape above the table (the base's underside is the lowest point).

**Output**: metres, z up, the lamp facing -y. By default (``origin="feet"``, as the human
prior) the bounding box is centred in x and y with the lowest vertex at z = 0; ``origin="centre"``
centres the bounding box; ``origin="rig"`` keeps the lamp's own frame (base axis on z, its
underside on z = 0), in which :meth:`LampPrior.bounds` holds and joints move only the links
after them. The faces are the same array for every shape and pose.

The mesh is the concatenation of eight closed, outward-wound primitives (:data:`PARTS`:
base, post, shoulder hub, lower arm, elbow hub, upper arm, wrist hub, shade), which overlap
where they join. A boolean union would need ``manifold3d`` (or Blender) behind
``trimesh.boolean``, and neither is installed. The concatenation is watertight (every edge
has two faces) and right for silhouettes: :func:`fd_active_recog.objects.render.rasterize_silhouette`
fills the union of the projected triangles (a pixel is set where the winding number of the
camera-turned faces is non-zero, and closed parts that overlap add to it with the same sign),
with ``closed=True`` as well as without, and the depth rasteriser keeps the nearest surface.
Its volume, however, counts the overlaps twice.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Real
from typing import Any, ClassVar

import numpy as np
import trimesh

from ..errors import ConfigError
from .latents import MotionPhase, unit_parameters, unit_value

PARAMETERS = ("base_radius", "post_height", "lower_arm", "upper_arm", "head_radius", "head_depth")
RANGES: dict[str, tuple[float, float]] = {
    "base_radius": (0.050, 0.110),
    "post_height": (0.010, 0.080),
    "lower_arm": (0.150, 0.320),
    "upper_arm": (0.100, 0.240),
    "head_radius": (0.025, 0.065),
    "head_depth": (0.040, 0.100),
}
DEFAULT_VALUE = 0.5
ORIGINS = ("feet", "centre", "rig")

BASE_THICKNESS = 0.020
POST_RADIUS = 0.012
LINK_RADIUS = 0.007
HUB_RADIUS = 0.013
HUB_HALF_LENGTH = 0.018
SHADE_NECK = 0.4  # the shade's narrow end over its mouth radius
FINE_SECTIONS = 48  # base and shade
COARSE_SECTIONS = 16  # post, links and hubs

JOINTS = ("shoulder", "elbow", "head")
JOINT_LIMITS: dict[str, tuple[float, float]] = {
    "shoulder": (-math.pi / 2.0, math.pi / 2.0),
    "elbow": (0.0, 5.0 * math.pi / 6.0),
    "head": (-math.pi / 2.0, math.pi),
}
REST = {"shoulder": -0.25, "elbow": 1.65, "head": 1.45}
NOD_ELBOW = 0.3
NOD_HEAD = -0.6
REACH_SHOULDER = 0.55
REACH_ELBOW = 1.0

# Links from the root, each moved by the joints before it; the parts each link carries.
LINKS = ("base", "lower_arm", "upper_arm", "head")
PARTS: dict[str, str] = {
    "base": "base",
    "post": "base",
    "shoulder_hub": "base",
    "lower_arm": "lower_arm",
    "elbow_hub": "lower_arm",
    "upper_arm": "upper_arm",
    "wrist_hub": "upper_arm",
    "shade": "head",
}
JOINT_MOVES = {"shoulder": ("lower_arm", "upper_arm", "head"), "elbow": ("upper_arm", "head"), "head": ("head",)}


def validate_shape(shape: Mapping[str, float] | None) -> dict[str, float]:
    """All six proportions as floats in [0, 1] (unnamed ones at 0.5); a ConfigError on anything else."""
    return unit_parameters(shape, PARAMETERS, DEFAULT_VALUE, "a lamp shape", "lamp proportion")


def dimensions(shape: Mapping[str, float] | None = None) -> dict[str, float]:
    """The physical sizes (metres) of a shape: each proportion mapped linearly onto its :data:`RANGES`."""
    values = validate_shape(shape)
    return {name: RANGES[name][0] + values[name] * (RANGES[name][1] - RANGES[name][0]) for name in PARAMETERS}


def shape_from_vector(x: Any) -> dict[str, float]:
    """A shape latent x_S as a vector in :data:`PARAMETERS` order to a shape dict."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if x.size != len(PARAMETERS):
        raise ConfigError(f"a lamp shape vector has {len(PARAMETERS)} entries ({', '.join(PARAMETERS)}), got {x.size}")
    return validate_shape(dict(zip(PARAMETERS, x.tolist(), strict=True)))


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real | np.floating | np.integer):
        raise ConfigError(f"{what} must be a number, not {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{what} must be finite, got {value}")
    return value


def _phase(value: Any, what: str) -> float:
    return unit_value(value, f"{what} phase")


@dataclass(frozen=True)
class JointAngles:
    """Explicit hinge angles (radians, about +x, positive towards -y); the defaults are the rest pose.

    `shoulder` is the lower arm's tilt from vertical, `elbow` the upper arm's bend from the lower
    arm's line, `head` the shade's from the upper arm's line; each within :data:`JOINT_LIMITS`.
    """

    shoulder: float = REST["shoulder"]
    elbow: float = REST["elbow"]
    head: float = REST["head"]

    def __post_init__(self):
        for name in JOINTS:
            value = _number(getattr(self, name), f"the {name} angle")
            lo, hi = JOINT_LIMITS[name]
            if not lo <= value <= hi:
                raise ConfigError(f"the {name} angle must lie in [{lo:.4f}, {hi:.4f}] rad, got {value}")
            object.__setattr__(self, name, value)

    def as_array(self) -> np.ndarray:
        """The angles (shoulder, elbow, head) as an array (3,)."""
        return np.array([self.shoulder, self.elbow, self.head])


@dataclass(frozen=True)
class Nod(MotionPhase):
    """A nod: 0 and 1 the rest pose, 0.25 the arm lowered and the shade aimed forward, 0.75 the reverse."""

    motion: ClassVar[str] = "nod"


@dataclass(frozen=True)
class Reach(MotionPhase):
    """A reach: 0 and 1 the rest pose, 0.5 both arm joints extended forward; the shade keeps its aim."""

    motion: ClassVar[str] = "reach"


PoseSpec = JointAngles | Nod | Reach | None
POSE_FAMILIES = ("rest", "nod", "reach")


def pose_from_latent(family: str, phase: float = 0.0) -> PoseSpec:
    """The pose of a pose latent x_A = (family, phase): family ``rest``, ``nod`` or ``reach``."""
    if family == "rest":
        return None
    if family == "nod":
        return Nod(_phase(phase, "nod"))
    if family == "reach":
        return Reach(_phase(phase, "reach"))
    raise ConfigError(f"unknown lamp pose family {family!r}; known: {', '.join(POSE_FAMILIES)}")


def nod(phase: float) -> JointAngles:
    """The nod's joint angles at a phase in [0, 1] (phase 1 is phase 0 exactly)."""
    s = math.sin(2.0 * math.pi * (_phase(phase, "nod") % 1.0))
    return JointAngles(REST["shoulder"], REST["elbow"] + NOD_ELBOW * s, REST["head"] + NOD_HEAD * s)


def reach(phase: float) -> JointAngles:
    """The reach's joint angles at a phase in [0, 1]: shoulder and elbow extend, the shade's aim stays."""
    s = 0.5 - 0.5 * math.cos(2.0 * math.pi * (_phase(phase, "reach") % 1.0))
    shoulder = REST["shoulder"] + (REACH_SHOULDER - REST["shoulder"]) * s
    elbow = REST["elbow"] + (REACH_ELBOW - REST["elbow"]) * s
    aim = REST["shoulder"] + REST["elbow"] + REST["head"]
    return JointAngles(shoulder, elbow, aim - shoulder - elbow)


def joint_angles(pose: PoseSpec = None) -> JointAngles:
    """The hinge angles of any pose specification (None is the rest pose)."""
    if pose is None:
        return JointAngles()
    if isinstance(pose, JointAngles):
        return pose
    if isinstance(pose, Nod):
        return nod(pose.phase)
    if isinstance(pose, Reach):
        return reach(pose.phase)
    raise ConfigError(f"a lamp pose is None, JointAngles, Nod or Reach, not {type(pose).__name__}")


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _frames(d: Mapping[str, float], a: JointAngles) -> np.ndarray:
    """Forward kinematics: the link frames (4, 4, 4) of sizes `d` at angles `a`, rig coordinates."""
    out = np.tile(np.eye(4), (len(LINKS), 1, 1))
    origin = np.array([0.0, 0.0, BASE_THICKNESS + d["post_height"]])
    angle = 0.0
    for k, (joint, length) in enumerate(zip(JOINTS, ("lower_arm", "upper_arm", None), strict=True), start=1):
        angle += getattr(a, joint)
        r = _rot_x(angle)
        out[k, :3, :3] = r
        out[k, :3, 3] = origin
        if length is not None:
            origin = origin + r[:, 2] * d[length]
    return out


def _unit_cylinder(sections: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-wound cylinder of radius 1 from z = 0 to z = 1."""
    m = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=sections)
    v = np.array(m.vertices, dtype=np.float64)
    v[:, 2] += 0.5
    return v, np.array(m.faces, dtype=np.int64)


class LampPrior:
    """The desk-lamp family: six proportions, three hinges, a mesh of eight closed primitives.

    Stateless apart from the templates built at construction (a millisecond); :meth:`mesh` and
    :meth:`vertices` then take well under a millisecond per lamp. :attr:`faces` is one array for
    every shape and pose; :attr:`part_vertices` and :attr:`part_faces` give each part's slices.
    """

    parameters = PARAMETERS
    pose_families = POSE_FAMILIES

    def __init__(self):
        fine, coarse = _unit_cylinder(FINE_SECTIONS), _unit_cylinder(COARSE_SECTIONS)
        self._templates = {name: fine if name in ("base", "shade") else coarse for name in PARTS}
        self.part_names = tuple(PARTS)
        self.part_vertices: dict[str, slice] = {}
        self.part_faces: dict[str, slice] = {}
        faces, v0, f0 = [], 0, 0
        for name in self.part_names:
            v, f = self._templates[name]
            self.part_vertices[name] = slice(v0, v0 + len(v))
            self.part_faces[name] = slice(f0, f0 + len(f))
            faces.append(f + v0)
            v0, f0 = v0 + len(v), f0 + len(f)
        self.faces = np.concatenate(faces)
        self.faces.setflags(write=False)
        self.vertex_count = v0

    # Shape -------------------------------------------------------------------------------------

    def dimensions(self, shape: Mapping[str, float] | None = None) -> dict[str, float]:
        """The physical sizes (metres) of a shape (see :func:`dimensions`)."""
        return dimensions(shape)

    def shoulder_height(self, shape: Mapping[str, float] | None = None) -> float:
        """Height of the shoulder hinge above the base's underside (metres)."""
        return BASE_THICKNESS + dimensions(shape)["post_height"]

    def bounds(self, shape: Mapping[str, float] | None = None) -> np.ndarray:
        """A box (2, 3), lower and upper corner, holding the lamp in ``rig`` coordinates in every pose.

        Every point of the arms and shade lies within ``lower_arm + upper_arm + hypot(head_depth,
        head_radius)`` of the shoulder in the y-z plane; across, x is bounded by the widest part.
        """
        d = dimensions(shape)
        sz = BASE_THICKNESS + d["post_height"]
        reach_yz = d["lower_arm"] + d["upper_arm"] + max(HUB_RADIUS, math.hypot(d["head_depth"], d["head_radius"]))
        half_x = max(d["base_radius"], d["head_radius"], HUB_HALF_LENGTH, POST_RADIUS)
        half_y = max(d["base_radius"], reach_yz)
        return np.array([[-half_x, -half_y, min(0.0, sz - reach_yz)], [half_x, half_y, sz + reach_yz]])

    # Pose --------------------------------------------------------------------------------------

    def posed_matrices(self, shape: Mapping[str, float] | None = None, pose: PoseSpec = None) -> np.ndarray:
        """The links' frames (4, 4, 4) in :data:`LINKS` order, ``rig`` coordinates: link origin at its hinge."""
        return _frames(dimensions(shape), joint_angles(pose))

    def joint_positions(self, shape: Mapping[str, float] | None = None, pose: PoseSpec = None) -> dict[str, np.ndarray]:
        """Hinge positions (``shoulder``, ``elbow``, ``wrist``) and the shade's ``mouth`` centre, ``rig`` frame."""
        d = dimensions(shape)
        m = self.posed_matrices(shape, pose)
        mouth = m[3, :3, 3] + m[3, :3, 2] * d["head_depth"]
        return {
            "shoulder": m[1, :3, 3].copy(),
            "elbow": m[2, :3, 3].copy(),
            "wrist": m[3, :3, 3].copy(),
            "mouth": mouth,
        }

    # Meshes ------------------------------------------------------------------------------------

    def _local(self, name: str, d: Mapping[str, float]) -> np.ndarray:
        """A part's vertices in its link's frame."""
        v = self._templates[name][0]
        x, y, z = v[:, 0], v[:, 1], v[:, 2]
        sz = BASE_THICKNESS + d["post_height"]
        if name == "base":
            r = d["base_radius"]
            return np.column_stack([r * x, r * y, BASE_THICKNESS * z])
        if name == "post":
            z0 = BASE_THICKNESS / 2.0  # sunk into the base
            return np.column_stack([POST_RADIUS * x, POST_RADIUS * y, z0 + (sz - z0) * z])
        if name in ("lower_arm", "upper_arm"):
            return np.column_stack([LINK_RADIUS * x, LINK_RADIUS * y, d[name] * z])
        if name == "shade":
            mouth = d["head_radius"]
            r = mouth * (SHADE_NECK + (1.0 - SHADE_NECK) * z)
            return np.column_stack([r * x, r * y, d["head_depth"] * z])
        # A hub: the template's axis turned onto x, centred on its hinge.
        centre = {"shoulder_hub": sz, "elbow_hub": d["lower_arm"], "wrist_hub": d["upper_arm"]}[name]
        return np.column_stack([HUB_HALF_LENGTH * (2.0 * z - 1.0), HUB_RADIUS * x, centre + HUB_RADIUS * y])

    def vertices(
        self, shape: Mapping[str, float] | None = None, pose: PoseSpec = None, origin: str = "feet"
    ) -> np.ndarray:
        """The lamp's vertices (V, 3) for a shape and a pose, metres, z up, placed by `origin`."""
        if origin not in ORIGINS:
            raise ConfigError(f"origin must be one of {', '.join(ORIGINS)}, not {origin!r}")
        d = dimensions(shape)
        frames = _frames(d, joint_angles(pose))
        out = np.empty((self.vertex_count, 3))
        for name in self.part_names:
            m = frames[LINKS.index(PARTS[name])]
            out[self.part_vertices[name]] = self._local(name, d) @ m[:3, :3].T + m[:3, 3]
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
        """The lamp as one triangle mesh (closed parts concatenated) for a shape and a pose."""
        return trimesh.Trimesh(self.vertices(shape, pose, origin), self.faces, process=False)

    def parts(
        self, shape: Mapping[str, float] | None = None, pose: PoseSpec = None, origin: str = "feet"
    ) -> dict[str, trimesh.Trimesh]:
        """Each closed part as its own mesh, by :data:`PARTS` name, placed as in :meth:`mesh`."""
        v = self.vertices(shape, pose, origin)
        out = {}
        for name in self.part_names:
            vs, fs = self.part_vertices[name], self.part_faces[name]
            out[name] = trimesh.Trimesh(v[vs], self.faces[fs] - vs.start, process=False)
        return out


_DEFAULT: dict[str, LampPrior] = {}


def default_prior() -> LampPrior:
    """One :class:`LampPrior` per process."""
    if "prior" not in _DEFAULT:
        _DEFAULT["prior"] = LampPrior()
    return _DEFAULT["prior"]


def lamp_mesh(shape: Mapping[str, float] | None = None, pose: PoseSpec = None, origin: str = "feet") -> trimesh.Trimesh:
    """The mesh of a shape latent (proportion dict) and a pose latent, from the default prior."""
    return default_prior().mesh(shape, pose, origin)
