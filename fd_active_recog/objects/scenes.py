"""Synthetic camera images of known objects in known poses: test images, benchmarks, the demo."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.camera import CameraIntrinsics
from ..geometry.frames import make_transform, own_from_centred, random_rotation
from .models import ObjectModel
from .render import ShadedRenderer


@dataclass
class SceneImage:
    """A rendered image with its ground truth."""

    image: np.ndarray  # (H, W, 3) uint8 RGB
    mask: np.ndarray  # (H, W) uint8 ground-truth silhouette
    T_cam_obj: np.ndarray  # pose of the object's own frame in the optical frame
    T_cam_centred: np.ndarray  # pose of the centred model frame
    object: str
    depth: np.ndarray | None = None  # (H, W) float32 metres along the optical axis, 0 where empty


def random_pose(
    rng: np.random.Generator,
    camera: CameraIntrinsics,
    distance_range: tuple[float, float] = (0.35, 0.7),
    position_spread: float = 0.25,
) -> np.ndarray:
    """T_cam_centred: uniform random orientation, random distance, object centre near the image centre."""
    d = rng.uniform(*distance_range)
    u = camera.cx + rng.uniform(-1, 1) * position_spread * camera.width / 2
    v = camera.cy + rng.uniform(-1, 1) * position_spread * camera.height / 2
    ray = np.array([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0])
    return make_transform(random_rotation(rng), d * ray / np.linalg.norm(ray))


def distance_range_for(radius: float, camera: CameraIntrinsics, fill: float = 0.6) -> tuple[float, float]:
    """Camera distances at which an object of bounding radius `radius` stays in view: from where
    it spans `fill` of the shorter half-image (with room for the position spread) to twice that."""
    half_tan = min(camera.width / camera.fx, camera.height / camera.fy) / 2.0
    near = max(radius / (fill * half_tan), 3.0 * radius, 0.05)
    return float(near), float(2.0 * near)


class SceneRenderer:
    """Shaded, noisy images of one object at a time on a plain or textured background."""

    def __init__(self, camera: CameraIntrinsics) -> None:
        self.camera = camera
        self._renderer = ShadedRenderer(camera)

    def render(
        self,
        model: ObjectModel,
        T_cam_centred: np.ndarray,
        rng: np.random.Generator,
        noise_sigma: float = 3.0,
    ) -> SceneImage:
        """Render with a random object colour, a random background and Gaussian sensor noise."""
        fg = tuple(rng.uniform(0.35, 0.95, size=3))
        bg = tuple(rng.uniform(0.0, 0.25, size=3)) if rng.random() < 0.7 else tuple(rng.uniform(0.0, 0.1, size=3))
        view = self._renderer.render(model.vertices, model.faces, T_cam_centred, colour=fg, background=bg)
        img = view.rgb.astype(np.float32)
        if noise_sigma > 0:
            img += rng.normal(0.0, noise_sigma, img.shape).astype(np.float32)
        image = np.clip(img, 0, 255).astype(np.uint8)
        T_cam_obj = own_from_centred(T_cam_centred, model.centre)
        return SceneImage(image, view.mask, T_cam_obj, T_cam_centred, model.name, view.depth)
