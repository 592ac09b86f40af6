"""Method C's verification at a fitted pose and camera: each class's mesh rendered to match the query.

The forests' candidates and the stored training silhouettes sit on the training grid of poses
and cameras, so the nearest template differs from the query in pose and camera about as much as
in shape, and the likelihood (5) then ranks classes by how near the grid they happen to fall.
Here each gallery class's mesh is fitted instead: the pose latent's phase (the motion stays the
best combination's) and the camera gamma = (azimuth, elevation) are refined by a compass search
on the oriented chamfer
cost between the query and the silhouette the prior's mesh projects there, and the likelihood
(5) is taken at the fit. The paper's inference verifies its candidates by the same projection of
the mesh; the search replaces the discrete candidate set by a local continuous one.

Search (deterministic; no time budget):
1. The best template combination (class, pose, camera) of the forests' candidates is the start.
2. The pose and camera are fitted with that class's mesh, starting steps half the training grid's
   spacing (phase 1 / (2 M_motion), azimuth 180 / K degrees, elevation `elevation_step_deg`).
3. Every gallery class (the first `max_classes` by P_S) is fitted from that pose and camera with
   half those steps. The pose is a property of the scene, so one shared start puts every class
   in the same basin; each class's own fit then absorbs the small pose and camera offsets its
   proportions need, and classes compete at their best, not at a grid point.

A compass step tries +-step on each coordinate, moves to the best improvement, and halves the
steps when none improves, until they are `min_scale` of the first. The motions are cycles (phase
0 and 1 are one pose), so the phase wraps; the elevation stays within `elevation_limits_deg`.
Meshes are rendered with the compiled outline renderer (`objects.silhouette_mesh`), which gives
the same silhouette as the training's rasteriser; a body is posed once per phase and cached for
the query.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..objects.silhouette_mesh import SilhouetteMesh
from .chamfer import OrientedDistanceTransform, edge_orientations, oriented_chamfer, oriented_chamfer_to_edges
from .features import align_silhouette
from .training import view_transforms

# The silhouette threshold of an aligned (area-averaged) silhouette, as the stored templates use it.
ALIGNED_THRESHOLD = 0.5


@dataclass(frozen=True)
class FitParams:
    """The pose-and-camera fit of method C's verification."""

    enabled: bool = True
    # Chosen on validation queries (seeds 11 and 12, not the benchmark's): a finer shared fit and
    # a coarser per-class one; 0.125 / 0.25 took 40 % more time for no more right answers.
    pose_min_scale: float = 0.0625  # the shared fit ends when its steps are this fraction of the first
    class_min_scale: float = 0.5  # each class's fit (from half the steps) likewise
    elevation_step_deg: float = 10.0  # the training cameras' elevations are random in a 50-degree band
    elevation_limits_deg: tuple[float, float] = (-60.0, 75.0)
    max_classes: int = 30  # classes fitted, by P_S; the rest get no posterior
    class_fits_phase: bool = True  # each class's fit moves the phase too, not only the camera

    def __post_init__(self) -> None:
        if not (0 < self.pose_min_scale <= 1 and 0 < self.class_min_scale <= 1):
            raise ConfigError("class fit: the min scales must be in (0, 1]")
        lo, hi = self.elevation_limits_deg
        if not (-90 <= lo < hi <= 90) or self.elevation_step_deg <= 0 or self.max_classes < 1:
            raise ConfigError("class fit: elevation limits within [-90, 90], a positive step, max_classes >= 1")


def unit_phase(phase: float) -> float:
    """A phase of a cyclic motion in [0, 1) (phase 0 and 1 are one pose; (-1e-17) % 1.0 is 1.0)."""
    p = float(phase) % 1.0
    return 0.0 if p >= 1.0 else p


def direction_of(azimuth: float, elevation: float) -> np.ndarray:
    """The unit camera direction (from the body towards the camera) of an azimuth and elevation (radians)."""
    ce = np.cos(elevation)
    return np.array([ce * np.cos(azimuth), ce * np.sin(azimuth), np.sin(elevation)])


def azimuth_elevation(direction: np.ndarray) -> tuple[float, float]:
    """Azimuth and elevation (radians) of a camera direction."""
    d = np.asarray(direction, dtype=np.float64)
    return float(np.arctan2(d[1], d[0])), float(np.arcsin(np.clip(d[2] / np.linalg.norm(d), -1.0, 1.0)))


class QuerySilhouette:
    """An aligned query silhouette with its edges and oriented distance transform, computed once."""

    def __init__(self, aligned: np.ndarray) -> None:
        self.mask = np.asarray(aligned) != 0
        self.points, self.angles = edge_orientations(self.mask)
        self.odt = OrientedDistanceTransform.of(self.mask)

    def cost(self, template: np.ndarray) -> float:
        """The symmetric oriented chamfer cost (Shotton eq. 2, both ways) of an aligned template; 1 if empty."""
        t = np.asarray(template) != 0
        if not t.any():
            return 1.0
        tp, ta = edge_orientations(t)
        there = oriented_chamfer(tp, ta, self.odt)
        back = oriented_chamfer_to_edges(self.points, self.angles, tp, ta)
        return 0.5 * (float(there) + float(back))


@dataclass
class Fit:
    """One class's mesh fitted to the query: its pose latent, camera and chamfer cost."""

    class_index: int
    motion: str
    phase: float
    azimuth: float  # radians
    elevation: float  # radians
    cost: float
    evaluations: int = 0

    @property
    def direction(self) -> np.ndarray:
        """The fitted camera direction."""
        return direction_of(self.azimuth, self.elevation)


class MeshSilhouettes:
    """Aligned silhouettes of a prior's meshes, posed once per (shape, motion, phase) and cached."""

    def __init__(self, family, size: int, camera, distance_radii: float) -> None:
        self.family = family
        self.size = size
        self.camera = camera
        self.distance_radii = distance_radii
        self._topology: SilhouetteMesh | None = None
        self._posed: dict[tuple, SilhouetteMesh] = {}

    def clear(self) -> None:
        """Forget the posed meshes (one query's)."""
        self._posed.clear()

    def __len__(self) -> int:
        """Posed meshes held."""
        return len(self._posed)

    def posed(self, shape: dict, motion: str, phase: float) -> SilhouetteMesh:
        """The body of a shape in a pose, ready for renders."""
        phase = unit_phase(phase)
        key = (tuple(sorted(shape.items())), motion, round(phase, 9))
        hit = self._posed.get(key)
        if hit is None:
            prior = self.family.prior
            vertices = prior.vertices(shape, self.family.pose(motion, phase), origin="centre")
            if self._topology is None:
                self._topology = SilhouetteMesh.of(vertices, prior.faces, closed=True, weld=False)
                hit = self._topology
            else:
                hit = self._topology.moved(vertices)
            self._posed[key] = hit
        return hit

    def aligned(self, mesh: SilhouetteMesh, direction: np.ndarray) -> np.ndarray:
        """The aligned binary silhouette of a posed mesh seen from a direction (as `render_aligned`)."""
        T = view_transforms(direction, mesh.radius, self.distance_radii)[0]
        full = mesh.render(T, self.camera).full()
        if not full.any():
            return np.zeros((self.size, self.size), bool)
        return align_silhouette(full, self.size) >= ALIGNED_THRESHOLD


def compass_search(cost: Callable[[np.ndarray], float], x0: Sequence[float], steps: Sequence[float],
                   min_scale: float, axes: Sequence[int] | None = None) -> tuple[np.ndarray, float, int]:
    """Minimise `cost` from x0: +-step on each coordinate of `axes` (all by default), move to the best
    improvement, halve the steps when none improves, stop below `min_scale` of the first."""
    x = np.asarray(x0, dtype=np.float64).copy()
    c = cost(x)
    evaluations = 1
    step = np.asarray(steps, dtype=np.float64)
    scale = 1.0
    while scale >= min_scale:
        best, best_cost = None, c
        for axis in range(len(x)) if axes is None else axes:
            for sign in (1.0, -1.0):
                y = x.copy()
                y[axis] += sign * scale * step[axis]
                cy = cost(y)
                evaluations += 1
                if cy < best_cost:
                    best, best_cost = y, cy
        if best is None:
            scale /= 2.0
        else:
            x, c = best, best_cost
    return x, c, evaluations


@dataclass
class ClassFitter:
    """Fits every gallery class's mesh to one query silhouette (the module's search)."""

    silhouettes: MeshSilhouettes
    shapes: list[dict]
    poses_per_motion: int
    cameras: int
    params: FitParams = field(default_factory=FitParams)

    def _limits(self) -> tuple[float, float]:
        lo, hi = self.params.elevation_limits_deg
        return float(np.radians(lo)), float(np.radians(hi))

    def fit_one(self, query: QuerySilhouette, class_index: int, motion: str, x0: Sequence[float],
                steps: Sequence[float], min_scale: float, axes: Sequence[int] | None = None) -> Fit:
        """Fit one class from x0 = (phase, azimuth, elevation)."""
        lo, hi = self._limits()
        shape = self.shapes[class_index]

        def cost(x: np.ndarray) -> float:
            if not lo <= x[2] <= hi:
                return np.inf
            mesh = self.silhouettes.posed(shape, motion, x[0])
            return query.cost(self.silhouettes.aligned(mesh, direction_of(x[1], x[2])))

        x, c, n = compass_search(cost, x0, steps, min_scale, axes)
        return Fit(class_index, motion, unit_phase(x[0]), float(x[1]), float(x[2]), float(c), n)

    def fit_all(self, query: QuerySilhouette, start_class: int, motion: str, phase: float,
                direction: np.ndarray, order: Sequence[int]) -> tuple[Fit, list[Fit]]:
        """The shared fit with `start_class`, then each class of `order` (at most max_classes) fitted from it."""
        az, el = azimuth_elevation(direction)
        lo, hi = self._limits()
        el = float(np.clip(el, lo, hi))
        steps = np.array([0.5 / max(1, self.poses_per_motion), np.pi / max(1, self.cameras),
                          np.radians(self.params.elevation_step_deg)])
        axes = None if self.params.class_fits_phase else (1, 2)
        fits = []
        try:
            shared = self.fit_one(query, start_class, motion, (phase, az, el), steps, self.params.pose_min_scale)
            x = (shared.phase, shared.azimuth, shared.elevation)
            for k in list(order)[: self.params.max_classes]:
                # A class's posed bodies are dead once its fit ends (the cache key holds the shape):
                # clearing here bounds the cache to one class, some 30 bodies of 1.2 MB.
                self.silhouettes.clear()
                # Each class's fit starts at the shared fit and only accepts improvements, so the
                # start class's own fit is never worse than the shared one.
                fits.append(self.fit_one(query, int(k), motion, x, steps / 2, self.params.class_min_scale, axes))
        finally:
            self.silhouettes.clear()
        return shared, fits
