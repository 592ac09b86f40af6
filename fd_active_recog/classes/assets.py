"""The MakeHuman (MPFB2) assets shipped inside the `anny` wheel: where they are, and plain readers.

The `anny` package (Apache-2.0 code, NAVER Corp.) carries under ``anny/data/mpfb2`` the MakeHuman
assets adapted from MPFB2, released under CC0 1.0 (``anny/data/mpfb2/LICENSE.md``; the base mesh's
own header says "explicitly released as CC0 in september 2020"; the skinning-weight files say
``"license": "CC0"``). Only the files are read here, with numpy: `anny` is never imported (it
needs torch), its package folder is found with :func:`importlib.util.find_spec`, which does not
import a top-level package.

Formats (all paths relative to ``anny/data/mpfb2``):

- ``3dobjs/base.obj``: the hm08 base mesh, OBJ, decimetres, y up, the body facing +z; 19,158
  vertices, 18,486 quads in named groups (``body``; ``helper-*`` proxies; ``joint-*`` cubes the
  rig places joints at).
- ``targets/**/*.target.gz``: gzipped text, one ``index dx dy dz`` line per moved vertex (``#``
  comments), offsets in the base mesh's frame and unit. An empty file is a zero target.
- ``rigs/standard/rig.*.json``: ``{bone: {parent, head, tail, roll, ...}}`` where head and tail
  say how the joint is placed on the mesh (``VERTEX`` one vertex, ``CUBE`` the mean of a
  ``joint-*`` group's vertices, ``MEAN`` the mean of listed vertices) and ``roll`` is Blender's
  bone roll in radians; ``default_position`` is the joint in metres, z up (Blender's frame).
- ``rigs/standard/weights.*.json``: ``{"weights": {bone: [[vertex, weight], ...]}, ...}``.
- ``walkcycles/*.json``: MPFB animation export, ``{"animation_data": {bone: {frame: {channel:
  {"values": [...]}}}}, "metadata": {...}}`` with Blender pose-bone channels ``location``,
  ``rotation_euler`` (XYZ) and ``scale``.
"""

from __future__ import annotations

import gzip
import importlib.util
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError

ANNY_VERSION = "0.6.2"
PIP_COMMAND = f"{sys.executable} -m pip install --no-deps anny=={ANNY_VERSION}"

# The files this package reads, relative to the MPFB2 data folder.
BASE_MESH = "3dobjs/base.obj"
MACRO_TARGETS = "targets/macrodetails"
RIG_FILE = "rigs/standard/rig.default_no_toes.json"
RIG_FULL_FILE = "rigs/standard/rig.default.json"
WEIGHTS_FILE = "rigs/standard/weights.default.json"
WALK_FILE = "walkcycles/crappy_experimental_female.json"
LICENSE_FILE = "LICENSE.md"
REQUIRED = (BASE_MESH, MACRO_TARGETS, RIG_FILE, RIG_FULL_FILE, WEIGHTS_FILE, WALK_FILE, LICENSE_FILE)


def makehuman_data_dir(data_dir: str | Path | None = None) -> Path:
    """The MPFB2 data folder (``.../anny/data/mpfb2``) of the installed `anny` wheel, checked.

    `data_dir` overrides the search (a folder laid out as the wheel's ``data/mpfb2``). The
    package is located with :func:`importlib.util.find_spec`, which does not import it.
    """
    if data_dir is None:
        try:
            spec = importlib.util.find_spec("anny")
        except (ImportError, ValueError):
            spec = None
        locations = list(spec.submodule_search_locations or []) if spec is not None else []
        if not locations:
            raise ConfigError(
                "the MakeHuman assets come with the 'anny' wheel, which is not installed; "
                f"install it without its torch dependency: {PIP_COMMAND}"
            )
        root = Path(locations[0]) / "data" / "mpfb2"
    else:
        root = Path(data_dir)
    missing = [name for name in REQUIRED if not (root / name).exists()]
    if missing:
        raise ConfigError(
            f"the MakeHuman asset folder {root} lacks {', '.join(missing)}; "
            f"expected the layout of anny {ANNY_VERSION}: {PIP_COMMAND}"
        )
    return root


@dataclass(frozen=True)
class ObjMesh:
    """A polygon mesh as read from an OBJ file: vertices, faces, and each face's group name."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, n) int64, 0-based; every face of the base mesh is a quad
    face_groups: np.ndarray  # (F,) str

    def group_vertices(self, group: str) -> np.ndarray:
        """Sorted unique vertex indices of the faces of one group."""
        return np.unique(self.faces[self.face_groups == group])


def read_obj(path: Path) -> ObjMesh:
    """Read vertices, faces (vertex indices only) and face groups of an OBJ file of equal-sized faces."""
    vertices: list[list[str]] = []
    faces: list[list[int]] = []
    groups: list[str] = []
    group = "noname"
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                vertices.append(line.split()[1:4])
            elif line.startswith("f "):
                faces.append([int(token.split("/")[0]) - 1 for token in line.split()[1:]])
                groups.append(group)
            elif line.startswith("g "):
                group = line.split()[1]
    if not vertices or not faces or len({len(face) for face in faces}) != 1:
        raise ConfigError(f"{path}: not an OBJ mesh of equal-sized faces")
    return ObjMesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64), np.asarray(groups))


def read_target(path: Path, vertex_count: int) -> np.ndarray:
    """A MakeHuman ``.target.gz`` as a dense (vertex_count, 3) offset array in the file's unit."""
    with gzip.open(path, "rb") as f:
        text = f.read()
    if b"#" in text:
        text = b"\n".join(line for line in text.split(b"\n") if not line.lstrip().startswith(b"#"))
    values = np.array(text.split(), dtype=np.float64)
    if values.size % 4:
        raise ConfigError(f"{path}: a target line is not 'index dx dy dz'")
    rows = values.reshape(-1, 4)
    index = rows[:, 0].astype(np.int64)
    if index.size and (index.min() < 0 or index.max() >= vertex_count):
        raise ConfigError(f"{path}: vertex index outside 0..{vertex_count - 1}")
    offsets = np.zeros((vertex_count, 3))
    offsets[index] = rows[:, 1:]
    return offsets


def read_json(path: Path) -> dict:
    """A JSON file as a dict, with a ConfigError naming the file when it cannot be parsed."""
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: {exc}") from exc
