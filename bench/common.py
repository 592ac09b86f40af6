"""Shared pieces of the benchmarks: test sets, error measures, tables."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fd_active_recog.geometry.camera import CameraIntrinsics, intrinsics_for_fov  # noqa: E402
from fd_active_recog.geometry.viewsphere import view_sphere_for_count  # noqa: E402
from fd_active_recog.objects.models import ObjectModel, load_objects_config  # noqa: E402
from fd_active_recog.objects.render import render_model_silhouette, silhouette_iou  # noqa: E402
from fd_active_recog.objects.scenes import SceneImage, SceneRenderer, random_pose  # noqa: E402
from fd_active_recog.paths import cache_dir  # noqa: E402
from fd_active_recog.silhouette.database import BuildSettings, Database, build_database, load_database  # noqa: E402

CAMERA: CameraIntrinsics = intrinsics_for_fov(640, 480, 60.0)


def symmetric_names(config: Path) -> set[str]:
    doc = yaml.safe_load(config.read_text())
    return {o["name"] for o in doc["objects"] if o.get("symmetric")}


def get_database(config: Path, views: int, chi: float, clusters: int = 50) -> tuple[Database, float]:
    """Build (timed) or load the cached database of a config."""
    models, defaults = load_objects_config(config)
    settings = BuildSettings(chi=chi, clusters=clusters, distance=float(defaults.get("distance", 0.5)))
    path = cache_dir() / "bench" / f"{config.stem}_{views}_{chi}_{clusters}.npz"
    db = build_database(models, view_sphere_for_count(views), settings, progress=False)
    db.save(path)
    return load_database(path), db.manifest["build_seconds"] / len(models)


@dataclass
class TestImage:
    scene: SceneImage
    model: ObjectModel
    distance: float


def render_test_set(models: list[ObjectModel], per_object: int, seed: int) -> list[TestImage]:
    """Random off-grid viewpoints (uniform random rotations), random distance and position, noise."""
    rng = np.random.default_rng(seed)
    renderer = SceneRenderer(CAMERA)
    out = []
    for _ in range(per_object):
        for m in models:
            T = random_pose(rng, CAMERA)
            out.append(TestImage(renderer.render(m, T, rng), m, float(np.linalg.norm(T[:3, 3]))))
    return out


def in_plane_error_deg(R_est: np.ndarray, R_true: np.ndarray) -> float:
    """Twist of R_est R_true^T about the optical axis, degrees."""
    M = R_est @ R_true.T
    return float(np.degrees(abs(np.arctan2(M[1, 0] - M[0, 1], M[0, 0] + M[1, 1]))))


def reprojection_iou(model: ObjectModel, T_cam_obj: np.ndarray, truth_mask: np.ndarray) -> float:
    return silhouette_iou(render_model_silhouette(model.vertices + model.centre, model.faces, T_cam_obj, CAMERA),
                          truth_mask)


def table(rows: list[dict], columns: list[str]) -> str:
    widths = [max(len(c), *(len(_fmt(r.get(c))) for r in rows)) for c in columns]
    lines = ["  ".join(c.rjust(w) for c, w in zip(columns, widths, strict=False))]
    for r in rows:
        lines.append("  ".join(_fmt(r.get(c)).rjust(w) for c, w in zip(columns, widths, strict=False)))
    return "\n".join(lines)


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def rss_mb(pid: int) -> float:
    """Resident memory (VmRSS) of a process, MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def latency_summary(results: list[dict]) -> dict:
    """Median and p95 of the image-to-`next_view` latency over per-episode results' lists, and
    of its part spent waiting for the poses that showed the camera still."""
    out = {}
    for key in ("next_view_latency_ms", "pose_wait_ms"):
        x = [v for r in results for v in r.get(key, [])]
        out[f"{key}_median"] = float(np.median(x)) if x else None
        out[f"{key}_p95"] = float(np.percentile(x, 95)) if x else None
    return out
