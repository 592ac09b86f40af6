"""Tessellated view sphere: icosphere viewpoints (faces or vertices) and their camera frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from ..errors import ConfigError
from .frames import look_at_rotation

# Number of views -> (subdivision level, placement) for the presets the CLI accepts.
PRESETS: dict[int, tuple[int, str]] = {}
for _level in range(5):
    PRESETS[20 * 4**_level] = (_level, "faces")
    PRESETS[10 * 4**_level + 2] = (_level, "vertices")


@dataclass(frozen=True)
class ViewSphere:
    """Unit viewpoint directions (object centre -> camera) with their neighbourhood graph."""

    directions: np.ndarray  # (V, 3)
    neighbours: np.ndarray  # (V, M) indices, -1 padded
    subdivisions: int
    placement: str

    def __len__(self) -> int:
        return len(self.directions)

    def camera_rotations(self) -> np.ndarray:
        """R_obj_cam (V, 3, 3) of cameras at each viewpoint looking at the centre, optical convention."""
        return look_at_rotation(-self.directions)

    def nearest(self, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Index of the nearest viewpoint and the angle to it (degrees) for (n, 3) directions."""
        d = np.atleast_2d(directions)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        cos = d @ self.directions.T
        idx = np.argmax(cos, axis=1)
        return idx, np.degrees(np.arccos(np.clip(cos[np.arange(len(d)), idx], -1, 1)))


def _neighbours_from_pairs(pairs: np.ndarray, count: int) -> np.ndarray:
    lists: list[set[int]] = [set() for _ in range(count)]
    for a, b in pairs:
        if a != b:
            lists[a].add(int(b))
            lists[b].add(int(a))
    width = max(len(s) for s in lists)
    out = np.full((count, width), -1, dtype=np.int32)
    for i, s in enumerate(lists):
        out[i, : len(s)] = sorted(s)
    return out


def make_view_sphere(subdivisions: int, placement: str = "faces") -> ViewSphere:
    """Icosahedron subdivided `subdivisions` times; viewpoints at face centres or at vertices."""
    if subdivisions < 0 or subdivisions > 6:
        raise ConfigError(f"view sphere subdivision level must be 0..6, got {subdivisions}")
    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    if placement == "faces":
        centres = ico.triangles_center
        directions = centres / np.linalg.norm(centres, axis=1, keepdims=True)
        neighbours = _neighbours_from_pairs(ico.face_adjacency, len(ico.faces))
    elif placement == "vertices":
        directions = ico.vertices / np.linalg.norm(ico.vertices, axis=1, keepdims=True)
        neighbours = _neighbours_from_pairs(ico.edges_unique, len(ico.vertices))
    else:
        raise ConfigError(f"view placement must be 'faces' or 'vertices', got {placement!r}")
    return ViewSphere(directions.astype(np.float64), neighbours, subdivisions, placement)


def view_sphere_for_count(n_views: int) -> ViewSphere:
    """View sphere with exactly `n_views` viewpoints (80 and 320: faces, as in paper A)."""
    if n_views not in PRESETS:
        options = ", ".join(str(n) for n in sorted(PRESETS))
        raise ConfigError(f"--views {n_views} is not a tessellation size; choose one of {options}")
    level, placement = PRESETS[n_views]
    return make_view_sphere(level, placement)
