"""Multi-process ROS 2 tests over loopback DDS: each test its own domain, nodes as real processes."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from fd_active_recog.ros.node_main import child_ros_env, stop_node_processes

BIN = Path(sys.executable).parent
_domains = itertools.count((os.getpid() * 7) % 60 + 20)


def ros_env(domain: int) -> dict:
    return child_ros_env(domain)


class RosSession:
    """A DDS domain for one test: starts node processes, calls services, cleans up."""

    def __init__(self, tmp_path: Path) -> None:
        import rclpy

        self.domain = next(_domains)
        self.env = ros_env(self.domain)
        self.tmp = tmp_path
        self.procs: list[tuple[subprocess.Popen, Path]] = []
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = self.env["FASTRTPS_DEFAULT_PROFILES_FILE"]
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node(f"test_client_{self.domain}", context=self.context)

    def start(self, exe: str, *ros_args: str) -> subprocess.Popen:
        log = self.tmp / f"{exe}_{len(self.procs)}.log"
        cmd = [str(BIN / exe), "--ros-args", *ros_args]
        proc = subprocess.Popen(cmd, env=self.env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.procs.append((proc, log))
        return proc

    def stop(self, proc: subprocess.Popen) -> None:
        stop_node_processes([proc], timeout=5)

    def wait_for_message(self, topic: str, msg_type, timeout: float = 30.0) -> None:
        """Block until one message arrives on `topic` (a freshly started node is up and publishing)."""
        import rclpy

        from fd_active_recog.ros.qos import SENSOR

        got = []
        sub = self.node.create_subscription(msg_type, topic, got.append, SENSOR)
        executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        deadline = time.monotonic() + timeout
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        executor.remove_node(self.node)
        self.node.destroy_subscription(sub)
        assert got, f"nothing on {topic} within {timeout} s\n{self.logs()}"

    def logs(self) -> str:
        return "\n".join(f"--- {log.name}\n{log.read_text()[-3000:]}" for _, log in self.procs)

    def trigger(self, service: str = "/recognizer/recognize", wait: float = 15.0, timeout: float = 90.0,
                call_async: bool = False):
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, service)
        assert client.wait_for_service(timeout_sec=wait), f"{service} never appeared\n{self.logs()}"
        # wait_for_service sees the server, not that its reply writer has matched this client: a
        # request sent at once can go unanswered under load.
        time.sleep(0.5)
        future = client.call_async(Trigger.Request())
        if call_async:
            return future
        return self.wait_future(future, timeout)

    def wait_future(self, future, timeout: float = 90.0):
        import rclpy

        executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        executor.remove_node(self.node)
        assert future.done(), f"no answer within {timeout} s\n{self.logs()}"
        response = future.result()
        return response.success, json.loads(response.message)

    def close(self) -> None:
        import rclpy

        for proc, _ in self.procs:
            self.stop(proc)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


OBJECTS = """
objects:
  - {name: bunny, mesh: "pybullet_data://bunny.obj", size: 0.18}
  - {name: duck, mesh: "pybullet_data://duck.obj", size: 0.16, up_axis: y}
  - {name: cube, primitive: {type: cube, size: 0.10}}
  - {name: cone, primitive: {type: cone, radius: 0.05, height: 0.14}}
"""


def camera(ros, world, obj, *extra, wait_topic="/camera/pose"):
    """Start a virtual camera and wait until it publishes (rendering start-up varies with load)."""
    from geometry_msgs.msg import PoseStamped

    proc = ros.start("fd-virtual-camera", "-p", f"config:={world / 'objects.yaml'}", "-p", f"object:={obj}",
                     "-p", "seed:=4", *extra)
    if wait_topic:
        ros.wait_for_message(wait_topic, PoseStamped)
    return proc


def recognizer(ros, world, *extra):
    return ros.start("fd-recognizer", "-p", f"database:={world / 'db.npz'}", *extra)


def sim_arm(ros, world, obj, *extra, wait=True):
    from geometry_msgs.msg import PoseStamped

    proc = ros.start("fd-sim-arm", "-p", f"config:={world / 'objects.yaml'}", "-p", f"object:={obj}",
                     "-p", "seed:=1", *extra)
    if wait:
        ros.wait_for_message("/camera/pose", PoseStamped)
    return proc
