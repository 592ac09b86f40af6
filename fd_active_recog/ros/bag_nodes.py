"""Bag recorder node (raw CDR straight to disk) and bag player (original timing)."""

from __future__ import annotations

import importlib
import threading
import time
from pathlib import Path

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node

from ..errors import BagError
from ..io.bags import DEFAULT_TOPICS, SegmentedBagWriter, open_bag
from .qos import COMMAND, SENSOR


def message_class(msgtype: str):
    """The rclpy message class of 'pkg/msg/Name'."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError):
        raise BagError(f"message type {msgtype!r} is not available in this installation") from None


def rosbags_qos(profile):
    """An rclpy QoSProfile as rosbags' `Qos` (the enums share rmw's numbering)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def duration(d) -> QosTime:
        return QosTime(*divmod(int(d.nanoseconds), 10**9))

    return Qos(QosHistory(int(profile.history)), int(profile.depth), QosReliability(int(profile.reliability)),
               QosDurability(int(profile.durability)), duration(profile.deadline), duration(profile.lifespan),
               QosLiveliness(int(profile.liveliness)), duration(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def qos_for(topic: str, reliable: bool = False):
    """Best effort for camera streams (accepts any publisher), reliable for the rest; `reliable`
    makes every topic reliable (no drops, but only reliable publishers match)."""
    if reliable:
        return COMMAND
    return SENSOR if topic.lstrip("/").startswith("camera/") else COMMAND


def parse_topics(specs: list[str] | None) -> dict[str, str]:
    """'topic' (a default topic) or 'topic:pkg/msg/Type' -> {topic: type}."""
    if not specs:
        return dict(DEFAULT_TOPICS)
    out = {}
    for spec in specs:
        topic, _, msgtype = spec.partition(":")
        msgtype = msgtype or DEFAULT_TOPICS.get(topic.lstrip("/"))
        if not msgtype:
            raise BagError(f"give the type of {topic!r} as {topic}:pkg/msg/Type")
        out[topic] = msgtype
    return out


class BagRecorderNode(Node):
    """Subscribes to topics as serialised messages and writes them unchanged."""

    def __init__(self, out: str, topics: dict[str, str], storage: str = "mcap", segment_seconds: float = 1.0,
                 reliable: bool = False, **kwargs) -> None:
        super().__init__("bag_recorder", **kwargs)
        self.writer = SegmentedBagWriter(out, storage, segment_seconds, self._offered_qos)
        self._lock = threading.Lock()
        self.counts = dict.fromkeys(topics, 0)
        for topic, msgtype in topics.items():
            cls = message_class(msgtype)
            # Written as the absolute name the topic resolves to (namespace and remaps applied), as
            # rosbag2 does: `ros2 bag play --topics /camera/image_raw` matches names exactly.
            self.writer.add_topic(self.resolve_topic_name(topic), msgtype)
            self.create_subscription(cls, topic, self._callback(topic), qos_for(topic, reliable), raw=True)
        self.get_logger().info(f"recording {len(topics)} topics to {out}")

    def _offered_qos(self, name: str) -> list:
        """The QoS profiles the publishers of `name` offer (rosbags `Qos`), as rosbag2 records them."""
        if not self.context.ok():
            return []  # shut down (Ctrl-C before any message): an empty bag has no publishers to ask
        try:
            return [rosbags_qos(info.qos_profile) for info in self.get_publishers_info_by_topic(name)]
        except Exception:  # noqa: BLE001 - the graph went away mid-query; the bag is still written
            return []

    def _callback(self, topic: str):
        name = self.resolve_topic_name(topic)

        def write(data: bytes) -> None:
            with self._lock:
                self.writer.write(name, self.get_clock().now().nanoseconds, data)
                self.counts[topic] += 1

        return write

    def close(self) -> None:
        """Finish the bag (the last segment and metadata.yaml)."""
        with self._lock:
            self.writer.close()


def record(out: str, topics: dict[str, str], storage: str, segment_seconds: float, duration: float | None,
           reliable: bool = False, ros_args: list[str] | None = None) -> dict:
    """Record until Ctrl-C, SIGTERM or `duration` seconds; returns the counts."""
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=ros_args)
    node = BagRecorderNode(out, topics, storage, segment_seconds, reliable)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = None if duration is None else time.monotonic() + duration
    try:
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.close()
        counts = dict(node.counts)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return counts


def play(path: str, rate: float = 1.0, start_offset: float = 0.0, loop: bool = False,
         topics: list[str] | None = None, remap: dict[str, str] | None = None,
         ros_args: list[str] | None = None) -> dict:
    """Publish a bag's messages with their original timing (scaled by `rate`)."""
    if not rate > 0:
        raise BagError(f"--rate must be positive, got {rate}")
    # Bags name their topics absolute (rosbag2) or, older ones of this package, relative: match both.
    remap = {old.lstrip("/"): new for old, new in (remap or {}).items()}
    reader = open_bag(Path(path))
    conns = [c for c in reader.connections if not topics or c.topic.lstrip("/") in {t.lstrip("/") for t in topics}]
    if not conns:
        reader.close()
        raise BagError(f"none of the topics {topics} is in {path}")
    rclpy.init(args=ros_args)
    node = rclpy.create_node("bag_player")
    pubs = {}
    for c in conns:
        name = remap.get(c.topic.lstrip("/"), c.topic)
        # Reliable publishers match reliable and best-effort subscribers alike, and deliver whole
        # large images where best effort on both sides loses fragments.
        pubs[c.id] = node.create_publisher(message_class(c.msgtype), name, qos_for(c.topic, reliable=True))
    # Messages published before a subscriber has matched are lost: wait for every topic to have
    # one (up to a few seconds; a bag may also be played to nobody).
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline and not all(pub.get_subscription_count() > 0 for pub in pubs.values()):
        time.sleep(0.05)
    time.sleep(1.0)  # a match is seen here before the writer and reader have finished their handshake
    published, lateness = 0, []
    start = reader.start_time + int(start_offset * 1e9)
    try:
        while True:
            t0 = time.monotonic()
            for conn, stamp, data in reader.messages(connections=conns, start=start):
                due = t0 + (stamp - start) / 1e9 / rate
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                lateness.append(time.monotonic() - due)
                pubs[conn.id].publish(data)
                published += 1
                if not rclpy.ok():
                    break
            if not loop or not rclpy.ok():
                break
    except KeyboardInterrupt:
        pass
    finally:
        reader.close()
        # Reliable delivery needs the writer alive until the readers have acknowledged: a player
        # that exits at once loses the last messages now and then.
        if rclpy.ok():
            for pub in pubs.values():
                pub.wait_for_all_acked(Duration(seconds=2))
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    lateness_ms = sorted(1e3 * x for x in lateness) or [0.0]
    return {"published": published, "timing_error_ms_median": lateness_ms[len(lateness_ms) // 2],
            "timing_error_ms_p95": lateness_ms[int(0.95 * (len(lateness_ms) - 1))]}


def record_command(args) -> dict:
    """`bag record` with parsed options (see `arguments.add_record_arguments`): the bag and its counts."""
    out = args.out or time.strftime("fd_bag_%Y%m%d_%H%M%S")
    counts = record(out, parse_topics(args.topics), args.storage, args.segment_seconds, args.duration, args.reliable)
    return {"bag": out, "messages": counts}


def recorder_main(args: list[str] | None = None) -> int:
    """`ros2 run fd_active_recog bag_recorder`: the same as `fd-active-recog bag record`."""
    import json
    import sys

    from rclpy.utilities import remove_ros_args

    from ..arguments import RECORD_HELP, OneLineParser, add_record_arguments
    from ..errors import FdError

    # A console script is called without arguments: they are on sys.argv (ROS arguments removed).
    argv = args if args is not None else remove_ros_args(sys.argv)[1:]
    parser = add_record_arguments(OneLineParser(prog="fd-active-recog bag record", description=RECORD_HELP))
    try:
        parsed = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already printed as one line
        return int(exc.code or 0)
    try:
        print(json.dumps(record_command(parsed)))
    except FdError as exc:
        print(f"fd-active-recog: error: {exc}", file=sys.stderr)
        return 2
    return 0
