"""PCL's own descriptors of a cloud: the reference that bench/depth_descriptors.py compares the numpy descriptors
of fd_active_recog/depth/ (PFH, FPFH, SHOT, VFH, CVFH, and the normals under them) with, value for value and in time.

PCL 1.13 comes from Debian's packages through apt (`apt-get install libpcl-dev pcl-tools`); it is no dependency of
the package. The C++ program bench/pcl_reference/pcl_describe.cpp is built with cmake on first use into the cache
(`$FD_ACTIVE_RECOG_CACHE` or `$XDG_CACHE_HOME/fd_active_recog`, else ~/.cache/fd_active_recog, under
pcl_reference/<hash of its sources>, so an edit of the source rebuilds it), never inside the repository.

    from pcl_reference import pcl_describe
    ref = pcl_describe(points, None, "fpfh", normal_radius=0.01, feature_radius=0.02, repeat=5)
    ref["histograms"]  # (N, 33), NaN rows where PCL found too few neighbours; ref["normals"], ref["timings_ms"]

Run as a script it builds the program and describes a box and a sphere as a depth camera at the origin sees them:

    .venv/bin/python bench/pcl_reference.py [--points 1000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fd_active_recog.io.point_clouds import write_pcd  # noqa: E402
from fd_active_recog.paths import cache_dir  # noqa: E402

SOURCE_DIR = Path(__file__).resolve().parent / "pcl_reference"
SOURCES = ("CMakeLists.txt", "pcl_describe.cpp")
DESCRIPTORS = ("pfh", "fpfh", "shot", "vfh", "cvfh", "normals")
# pcl_describe(..., **cvfh_options) keyword -> command-line flag (CVFHEstimation setter).
CVFH_OPTIONS = {
    "eps_angle": "--cvfh-eps-angle",  # setEPSAngleThreshold (radians)
    "curvature": "--cvfh-curvature",  # setCurvatureThreshold
    "cluster_tolerance": "--cvfh-cluster-tolerance",  # setClusterTolerance (m)
    "min_points": "--cvfh-min-points",  # setMinPoints
    "radius_normals": "--cvfh-radius-normals",  # setRadiusNormals (m)
}
INSTALL_HINT = "install libpcl-dev pcl-tools (sudo apt-get install libpcl-dev pcl-tools), and cmake and g++"


class PclReferenceError(RuntimeError):
    """pcl_describe cannot be built (PCL, cmake or a compiler missing) or failed on a cloud."""


def source_hash() -> str:
    """A hash of the program's sources: the name of its build folder."""
    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode() + b"\0" + (SOURCE_DIR / name).read_bytes() + b"\0")
    return h.hexdigest()[:16]


def executable(rebuild: bool = False) -> Path:
    """The built pcl_describe, building it first where its sources have no build yet."""
    root = cache_dir() / "pcl_reference" / source_hash()
    exe = root / "build" / "pcl_describe"
    if exe.is_file() and not rebuild:
        return exe
    for tool in ("cmake", "c++"):
        if shutil.which(tool) is None:
            raise PclReferenceError(f"{tool} not found: {INSTALL_HINT}")
    root.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="build-", dir=root))
    try:
        steps = [
            ["cmake", "-S", str(SOURCE_DIR), "-B", str(work), "-DCMAKE_BUILD_TYPE=Release"],
            ["cmake", "--build", str(work), "--parallel", str(os.cpu_count() or 1)],
        ]
        for cmd in steps:
            run = subprocess.run(cmd, capture_output=True, text=True)
            if run.returncode != 0:
                log = (run.stdout + run.stderr).strip()
                configure = cmd is steps[0]
                if (configure and "PCL" in log) or (not configure and "pcl/" in log and "No such file" in log):
                    raise PclReferenceError(f"PCL 1.13 not found: {INSTALL_HINT}\n{log[-2000:]}")
                raise PclReferenceError(f"building pcl_describe failed ({' '.join(cmd)}):\n{log[-4000:]}")
        if (root / "build").exists() and rebuild:
            shutil.rmtree(root / "build")
        try:
            os.rename(work, root / "build")  # atomic; another process may have got there first
        except OSError:
            if not exe.is_file():
                raise
        for stale in root.parent.iterdir():  # builds of earlier sources
            if stale.is_dir() and stale != root:
                shutil.rmtree(stale, ignore_errors=True)
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
    return exe


def pcl_describe(points: np.ndarray, normals: np.ndarray | None, descriptor: str, *,
                 normal_radius: float | None = None, feature_radius: float | None = None,
                 viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0), repeat: int = 1,
                 curvature: np.ndarray | None = None, **cvfh_options: float) -> dict:
    """PCL's `descriptor` of the cloud (normals estimated by PCL where `normals` is None) as pcl_describe's JSON,
    with histograms, normals, curvature (and lrf, cvfh_centroids, cvfh_dominant_normals) as float arrays.

    feature_radius is the neighbourhood of PFH, FPFH and SHOT (and SHOT's LRF radius); VFH and CVFH search none,
    so it is not passed for them. Given normals go with `curvature` (0 where None), which CVFH filters on."""
    if descriptor not in DESCRIPTORS:
        raise ValueError(f"descriptor must be one of {DESCRIPTORS}, got {descriptor!r}")
    unknown = set(cvfh_options) - set(CVFH_OPTIONS)
    if unknown:
        raise TypeError(f"unknown CVFH options {sorted(unknown)} (known: {sorted(CVFH_OPTIONS)})")
    if cvfh_options and descriptor != "cvfh":
        raise ValueError(f"CVFH options {sorted(cvfh_options)} given for descriptor {descriptor!r}")
    if normals is None and normal_radius is None:
        raise ValueError("normal_radius is needed when PCL estimates the normals (normals=None)")
    if feature_radius is None and descriptor in ("pfh", "fpfh", "shot"):
        raise ValueError(f"feature_radius is needed for {descriptor}")
    cmd = [str(executable()), "--descriptor", descriptor, "--repeat", str(int(repeat)),
           "--viewpoint", *(repr(float(v)) for v in viewpoint)]
    if normals is not None:
        cmd.append("--use-given-normals")
    if normal_radius is not None:
        cmd += ["--normal-radius", repr(float(normal_radius))]
    if feature_radius is not None and descriptor in ("pfh", "fpfh", "shot"):
        cmd += ["--feature-radius", repr(float(feature_radius))]
    for key, value in cvfh_options.items():
        cmd += [CVFH_OPTIONS[key], str(int(value)) if key == "min_points" else repr(float(value))]
    with tempfile.TemporaryDirectory(prefix="pcl_describe-") as tmp:
        cloud, out = Path(tmp) / "cloud.pcd", Path(tmp) / "out.json"
        write_pcd(cloud, points, normals, binary=True, curvature=curvature)
        run = subprocess.run([*cmd, str(cloud), str(out)], capture_output=True, text=True)
        if run.returncode != 0:
            raise PclReferenceError(f"pcl_describe failed (exit {run.returncode}): {run.stderr.strip()}")
        result = json.loads(out.read_text())
    result["command"] = cmd
    result["stderr"] = run.stderr  # PCL's warnings (L_ERROR and above unless --verbose)
    for key in ("histograms", "normals", "lrf", "cvfh_centroids", "cvfh_dominant_normals"):
        if key in result:
            rows = result[key]
            result[key] = np.array(rows, dtype=np.float64).reshape(len(rows), len(rows[0]) if rows else 0)
    result["curvature"] = np.array(result["curvature"], dtype=np.float64)
    return result


# ---- a depth camera's view of simple shapes, for the self-check --------------------------------------------


def rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    """Rotation matrix Rz @ Ry @ Rx (radians)."""
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _first_hits(shape: str, rays: np.ndarray, centre: np.ndarray, size: float, R: np.ndarray) -> np.ndarray:
    """Ray parameters t (inf for a miss) of rays from the origin to a sphere (radius size/2) or a box (side size)."""
    if shape == "sphere":
        b = rays @ centre
        disc = b * b - (centre @ centre - (size / 2) ** 2)
        return np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
    # Slab test in the box's frame: the origin at -R^T c, the rays R^T d.
    o = -(R.T @ centre)
    d = rays @ R
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-size / 2 - o) / d
        t2 = (size / 2 - o) / d
    near = np.nanmax(np.minimum(t1, t2), axis=1)
    far = np.nanmin(np.maximum(t1, t2), axis=1)
    return np.where((near <= far) & (near > 0), near, np.inf)


def depth_view(shape: str = "box", points: int = 1000, distance: float = 0.5, size: float = 0.1,
               noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """About `points` points of a box (side `size`, turned to show three faces) or a sphere (diameter `size`) at
    `distance` along +z, as a pinhole depth camera at the origin looking along +z sees them (a square pixel grid)."""
    centre = np.array([0.0, 0.0, distance])
    R = rotation(0.5, 0.6, 0.2)
    half = np.arctan(size / distance)  # the half-angle that holds the object

    def grid(m: int) -> np.ndarray:
        u = np.tan(np.linspace(-half, half, m))
        x, y = np.meshgrid(u, u)
        rays = np.stack([x.ravel(), y.ravel(), np.ones(m * m)], axis=1)
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)

    m = 64
    frac = np.isfinite(_first_hits(shape, grid(m), centre, size, R)).mean()
    m = max(8, round(np.sqrt(points / max(frac, 1e-6))))
    rays = grid(m)
    t = _first_hits(shape, rays, centre, size, R)
    hit = np.isfinite(t)
    cloud = rays[hit] * t[hit, None]
    if noise:
        cloud = cloud + np.random.default_rng(seed).normal(scale=noise, size=cloud.shape) * rays[hit]
    return cloud


def sums(descriptor: str, h: np.ndarray) -> str:
    """The sums of each sub-histogram of the finite rows of `h` (mean over rows) as text."""
    finite = h[np.isfinite(h).all(axis=1)]
    if len(finite) == 0:
        return "no finite rows"
    parts = {"pfh": [125], "fpfh": [11, 11, 11], "vfh": [45, 45, 45, 45, 128], "cvfh": [45, 45, 45, 45, 128],
             "shot": [352]}[descriptor]
    edges = np.cumsum([0, *parts])
    per_row = np.stack([finite[:, a:b].sum(axis=1) for a, b in zip(edges[:-1], edges[1:], strict=True)], axis=1)
    text = "sums " + " ".join(f"{v:.4g}" for v in per_row.mean(axis=0))
    if descriptor == "shot":
        text += f"  L2 norm {np.linalg.norm(finite, axis=1).mean():.4g}"
    if len(finite) > 1:
        text += f"  (row spread {np.ptp(per_row, axis=0).max():.3g})"
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=1000, help="about this many points per view")
    parser.add_argument("--repeat", type=int, default=5, help="timings are medians over this many runs")
    parser.add_argument("--normal-radius", type=float, default=0.01)
    parser.add_argument("--feature-radius", type=float, default=0.02)
    args, _ = parser.parse_known_args()  # ./run.sh bench passes its arguments to every benchmark
    try:
        exe = executable()
    except PclReferenceError as exc:
        print(f"pcl_reference: skipped: {exc}", file=sys.stderr)
        return
    print(f"pcl_describe: {exe}")
    radii = dict(normal_radius=args.normal_radius, feature_radius=args.feature_radius)
    for shape in ("box", "sphere"):
        cloud = depth_view(shape, args.points)
        print(f"\n{shape}: {len(cloud)} points seen from the origin (0.1 m at 0.5 m), radii {radii}")
        print(f"{'descriptor':10} {'rows':>5} {'NaN':>4} {'normals ms':>10} {'descr. ms':>10}  sub-histogram sums")
        for descriptor in DESCRIPTORS:
            ref = pcl_describe(cloud, None, descriptor, repeat=args.repeat, **radii)
            h = ref["histograms"]
            t = ref["timings_ms"]
            text = sums(descriptor, h) if descriptor != "normals" else (
                f"{np.isnan(ref['normals']).any(axis=1).sum()} NaN normals, "
                f"mean curvature {np.nanmean(ref['curvature']):.4g}")
            descr_ms = "-" if t["descriptor"] is None else f"{t['descriptor']:.2f}"
            print(f"{descriptor:10} {len(h):5d} {ref['nan_rows']:4d} {t['normals']:10.2f} {descr_ms:>10}  {text}")
            if descriptor == "cvfh":
                p = ref["parameters"]
                print(f"{'':10} CVFH eps_angle {p['eps_angle']} curvature {p['curvature_threshold']} "
                      f"cluster_tolerance {p['cluster_tolerance']} min_points {p['min_points']} "
                      f"radius_normals {p['radius_normals']} (PCL defaults: {p['pcl_defaults_used']})")


if __name__ == "__main__":
    main()
