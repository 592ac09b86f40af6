"""Bag replay: a recorded bag's views fed into the Engine offline (no DDS), with the answer the
live `~/recognize` service gives."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..errors import BagError
from ..io.bags import Frame, read_frames
from ..io.pose_pairing import same_view
from .engine import Engine, result_document
from .stop_reasons import StopReason


def settled_frames(frames: list[Frame]) -> list[Frame]:
    """The views an episode would have used: the first frame of each period in which the camera
    stood still, unless it stands at a view already taken (the live node's rule too)."""
    out: list[Frame] = []
    moving = True
    for f in frames:
        if f.still and moving and not any(same_view(f.T_world_cam, g.T_world_cam) for g in out):
            out.append(f)
        moving = not f.still
    if not out and frames:
        out.append(frames[0])
    return out


def used_frame(frames: list[Frame], stamp: int, T_world_cam: np.ndarray) -> Frame:
    """The frame a recorded step used; when the recorder dropped it (best-effort streams), the
    nearest-in-time frame taken from the same camera pose."""
    exact = [f for f in frames if f.stamp_ns == stamp]
    if exact:
        return exact[0]
    same_pose = [f for f in frames if np.linalg.norm(f.T_world_cam[:3, 3] - T_world_cam[:3, 3]) < 0.002]
    pool = same_pose or frames
    return min(pool, key=lambda f: abs(f.stamp_ns - stamp))


def recognize_bag(path: str | Path, engine: Engine, image_topic: str = "camera/image_raw",
                  pose_topic: str = "camera/pose", info_topic: str = "camera/camera_info") -> dict:
    """Feed a bag's views into the Engine (no DDS) and return the live service's JSON document.

    The views are the images the live recognizer used when the bag holds its step records;
    otherwise one frame per still period of the camera."""
    t0 = time.perf_counter()
    skipped: list[str] = []
    frames, used = read_frames(path, image_topic, pose_topic, info_topic, skipped)
    if not frames:
        raise BagError(f"{path} has no image with a camera pose (same stamp, or from a still camera) and "
                       "a camera_info before it")
    views = [used_frame(frames, stamp, T) for stamp, T in used] or settled_frames(frames)
    engine.reset()
    taken = []
    for frame in views:
        step = engine.observe(frame.image, frame.camera, frame.T_world_cam, depth=frame.depth)
        taken.append({"stamp_ns": frame.stamp_ns, "camera_pose": {"matrix": frame.T_world_cam.tolist()},
                      "depth": frame.depth is not None, "flags": step.flags})
        if engine.done:
            break
    doc = result_document(engine.result(), taken, time.perf_counter() - t0,
                          None if engine.done else StopReason.END_OF_BAG)
    doc["frames_in_bag"] = len(frames)
    doc["problems_skipped"] = len(skipped)  # undecodable images, invalid poses or camera_info, bad messages
    doc["skipped"] = skipped[:5]
    return doc
