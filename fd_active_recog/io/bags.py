"""rosbag2 bags without ROS: info, crash-tolerant segmented writing of raw CDR, and offline
recognition that feeds recorded (image, pose) pairs straight into the Engine."""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..errors import BagError, FdError, ImageError
from ..geometry.camera import CameraIntrinsics
from .pose_pairing import PoseHistory

# What `bag record` takes by default: the camera side and the recognizer's outputs.
DEFAULT_TOPICS = {
    "camera/image_raw": "sensor_msgs/msg/Image",
    "camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "camera/pose": "geometry_msgs/msg/PoseStamped",
    "camera/depth/image_raw": "sensor_msgs/msg/Image",
    "next_view": "geometry_msgs/msg/PoseStamped",
    "recognizer/object_pose": "geometry_msgs/msg/PoseStamped",
    "recognizer/steps": "std_msgs/msg/String",
}
STORAGE = {"mcap": ".mcap", "sqlite3": ".db3"}


def typestore():
    """The ROS 2 Jazzy message definitions of rosbags."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def open_bag(path: Path):
    """An opened rosbags Reader; BagError for a missing or unreadable bag."""
    from rosbags.rosbag2 import Reader

    p = Path(path)
    if not p.exists():
        raise BagError(f"bag not found: {p}")
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # rosbags raises several types for damaged bags
        raise BagError(f"{p} is not a readable rosbag2 bag: {' '.join(str(exc).split())}") from None
    return reader


def bag_info(path: str | Path) -> dict:
    """Topics with types and counts, duration, start time, storage and files of a bag."""
    reader = open_bag(Path(path))
    try:
        topics = {}
        for c in reader.connections:
            entry = topics.setdefault(c.topic, {"type": c.msgtype, "count": 0})
            entry["count"] += c.msgcount
        meta = yaml.safe_load((Path(path) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return {
            "path": str(path),
            "storage": meta.get("storage_identifier"),
            "files": list(meta.get("relative_file_paths", [])),
            "duration_s": reader.duration / 1e9,
            "start_ns": reader.start_time,
            "message_count": reader.message_count,
            "topics": topics,
        }
    finally:
        reader.close()


class SegmentedBagWriter:
    """Writes a rosbag2 bag as a series of closed storage files, so that a crash loses at most
    the segment being written; metadata.yaml always lists every closed segment."""

    def __init__(self, path: str | Path, storage: str = "mcap", segment_seconds: float = 1.0,
                 offered_qos: Callable[[str], Sequence] | None = None) -> None:
        """`offered_qos(topic)`: the QoS profiles (rosbags `Qos`) its publishers offer, asked as each
        segment opens and written into its metadata, as `ros2 bag record` does."""
        if storage not in STORAGE:
            raise BagError(f"storage must be one of {', '.join(STORAGE)}, got {storage!r}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} already exists: choose a new bag name")
        self.path.mkdir(parents=True)
        self.storage = storage
        self.segment_seconds = segment_seconds
        self.topics: dict[str, str] = {}
        self.segments: list[dict] = []
        self._writer = None
        self._connections: dict[str, object] = {}
        self._segment_started = 0.0
        self._typestore = typestore()
        self._offered_qos = offered_qos

    def _qos_of(self, topic: str) -> Sequence:
        return tuple(self._offered_qos(topic)) if self._offered_qos is not None else ()

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare a topic before writing to it."""
        try:
            self._typestore.types[msgtype]
        except KeyError:
            raise BagError(f"unknown message type {msgtype!r}") from None
        self.topics[topic] = msgtype
        if self._writer is not None:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self._typestore,
                                                                   offered_qos_profiles=self._qos_of(topic))

    def _open_segment(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        k = len(self.segments)
        tmp = self.path / f".segment_{k}"
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(tmp, version=9, storage_plugin=plugin)
        self._writer.open()
        self._connections = {
            t: self._writer.add_connection(t, m, typestore=self._typestore, offered_qos_profiles=self._qos_of(t))
            for t, m in self.topics.items()
        }
        self._segment_started = time.monotonic()

    def write(self, topic: str, timestamp_ns: int, cdr: bytes) -> None:
        """Append one serialised message (CDR, as received from the middleware)."""
        if self._writer is None:
            self._open_segment()
        elif time.monotonic() - self._segment_started >= self.segment_seconds:
            self._close_segment()
            self._open_segment()
        self._writer.write(self._connections[topic], int(timestamp_ns), cdr)

    def _close_segment(self) -> None:
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        tmp = writer.path
        writer.close()
        meta = yaml.safe_load((tmp / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        if meta["message_count"]:
            src = tmp / meta["relative_file_paths"][0]
            name = f"{self.path.name}_{len(self.segments)}{STORAGE[self.storage]}"
            src.replace(self.path / name)
            meta["relative_file_paths"] = [name]
            meta["files"][0]["path"] = name
            self.segments.append(meta)
            self._write_metadata()
        shutil.rmtree(tmp, ignore_errors=True)

    def _write_metadata(self) -> None:
        segs = self.segments
        start = min(s["starting_time"]["nanoseconds_since_epoch"] for s in segs)
        end = max(s["starting_time"]["nanoseconds_since_epoch"] + s["duration"]["nanoseconds"] for s in segs)
        topics: dict[str, dict] = {}
        for s in segs:
            for t in s["topics_with_message_count"]:
                name = t["topic_metadata"]["name"]
                if name in topics:
                    topics[name]["message_count"] += t["message_count"]
                    if not topics[name]["topic_metadata"].get("offered_qos_profiles"):
                        # A publisher discovered after the first segment opened: its QoS is in a later one.
                        topics[name]["topic_metadata"] = t["topic_metadata"]
                else:
                    topics[name] = {"topic_metadata": t["topic_metadata"], "message_count": t["message_count"]}
        info = {**segs[0]}
        info.update(
            relative_file_paths=[s["relative_file_paths"][0] for s in segs],
            files=[s["files"][0] for s in segs],
            starting_time={"nanoseconds_since_epoch": start},
            duration={"nanoseconds": end - start},
            message_count=sum(s["message_count"] for s in segs),
            topics_with_message_count=list(topics.values()),
        )
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
        tmp.replace(self.path / "metadata.yaml")

    def close(self) -> None:
        """Close the last segment; the bag is complete."""
        self._close_segment()
        if not self.segments:
            # An empty bag is still a valid bag: write one empty segment.
            self._open_segment()
            writer, self._writer = self._writer, None
            writer.close()
            tmp = writer.path
            meta = yaml.safe_load((tmp / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            name = f"{self.path.name}_0{STORAGE[self.storage]}"
            (tmp / meta["relative_file_paths"][0]).replace(self.path / name)
            meta["relative_file_paths"] = [name]
            meta["files"][0]["path"] = name
            self.segments.append(meta)
            self._write_metadata()
            shutil.rmtree(tmp, ignore_errors=True)


@dataclass
class Frame:
    """A recorded camera frame with the pose it was taken from."""

    stamp_ns: int
    image: np.ndarray
    T_world_cam: np.ndarray
    camera: CameraIntrinsics
    still: bool = True  # the camera stood still when it was taken (see PoseHistory.still_at)
    depth: np.ndarray | None = None  # registered depth with the image's stamp, float32 metres, when recorded


def _match(topic: str, wanted: str) -> bool:
    return topic.lstrip("/") == wanted.lstrip("/") or topic.endswith("/" + wanted.lstrip("/"))


def read_frames(
    path: str | Path,
    image_topic: str = "camera/image_raw",
    pose_topic: str = "camera/pose",
    info_topic: str = "camera/camera_info",
    skipped: list[str] | None = None,
    depth_topic: str | None = "camera/depth/image_raw",
) -> tuple[list[Frame], list[tuple[int, np.ndarray]]]:
    """Frames (image + its camera pose, see PoseHistory + latest camera_info) in time order, and the (stamp,
    camera pose) of each view the recognizer used (from its `~/steps` records), if recorded.

    An image that cannot be decoded is left out (and described in `skipped`): one bad frame must
    not cost the whole bag. A bag with no decodable image at all is a BagError. A depth image
    with an image's stamp (a registered depth camera stamps both alike) goes with that frame;
    one that cannot be decoded is described in `skipped` and the frame goes without depth.
    """
    skipped = [] if skipped is None else skipped
    from .messages import (
        camera_info_to_intrinsics,
        compressed_to_array,
        depth_to_metres,
        image_to_array,
        pose_to_matrix,
        stamp_ns,
    )

    reader = open_bag(Path(path))
    store = typestore()
    try:
        conns = reader.connections
        depths = [c for c in conns if depth_topic and _match(c.topic, depth_topic)
                  and c.msgtype == "sensor_msgs/msg/Image"]
        images = [c for c in conns if c not in depths and (
            _match(c.topic, image_topic) or _match(c.topic, image_topic + "/compressed"))]
        poses = [c for c in conns if _match(c.topic, pose_topic)]
        infos = [c for c in conns if _match(c.topic, info_topic)]
        steps = [c for c in conns if c.topic.endswith("recognizer/steps")]
        missing = [t for t, c in ((image_topic, images), (pose_topic, poses), (info_topic, infos)) if not c]
        if missing:
            have = sorted({c.topic for c in conns})
            raise BagError(f"{path} has no {', '.join(missing)} (topics in the bag: {have})")
        usable = {"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"}
        if not any(c.msgtype in usable for c in images):
            raise BagError(f"{image_topic} in {path} is of type {images[0].msgtype}, not an image")
        pose_history = PoseHistory()
        info = None
        raw_images = []
        raw_depths: dict[int, object] = {}
        used: list[tuple[int, np.ndarray]] = []
        for conn, _t, data in reader.messages(connections=images + poses + infos + steps + depths):
            try:
                msg = store.deserialize_cdr(data, conn.msgtype)
            except Exception as exc:  # rosbags raises several types for a damaged message
                skipped.append(f"a {conn.msgtype} message on {conn.topic} cannot be decoded: {exc}")
                continue
            if conn in poses:
                try:
                    pose_history.add(stamp_ns(msg.header.stamp), pose_to_matrix(msg.pose))
                except ValueError:
                    skipped.append(f"camera pose at stamp {stamp_ns(msg.header.stamp)}: not a valid pose")
            elif conn in infos:
                try:
                    info = camera_info_to_intrinsics(msg)
                except FdError as exc:  # e.g. an uncalibrated driver's all-zero K at start-up
                    skipped.append(f"camera_info at stamp {stamp_ns(msg.header.stamp)}: {exc}")
            elif conn in steps:
                import json

                doc = json.loads(msg.data)
                if "stamp_ns" in doc:
                    used.append((int(doc["stamp_ns"]), np.asarray(doc["T_world_cam"], float)))
            elif conn in depths:
                raw_depths[stamp_ns(msg.header.stamp)] = msg
            else:
                raw_images.append((stamp_ns(msg.header.stamp), conn.msgtype, msg, info))
        frames = []
        bad_images = 0
        for stamp, msgtype, msg, info_at in raw_images:
            T = pose_history.pose_at(stamp)
            if T is None or info_at is None:
                continue
            try:
                pixels = compressed_to_array(msg) if msgtype.endswith("CompressedImage") else image_to_array(msg)
            except ImageError as exc:
                bad_images += 1
                skipped.append(f"image at stamp {stamp}: {exc}")
                continue
            depth = None
            if stamp in raw_depths:
                try:
                    depth = depth_to_metres(raw_depths[stamp])
                except ImageError as exc:
                    skipped.append(f"depth at stamp {stamp}: {exc}")
            frames.append(Frame(stamp, pixels, T, info_at, pose_history.still_at(stamp), depth))
        if not frames and skipped:
            raise BagError(f"{path}: no usable image with a camera pose and camera_info among its {len(raw_images)} "
                           f"images ({bad_images} undecodable; {len(skipped)} problems, the first: {skipped[0]})")
        return frames, used
    except FdError:
        raise
    except Exception as exc:
        raise BagError(f"{path} is damaged: {exc}") from None
    finally:
        reader.close()
