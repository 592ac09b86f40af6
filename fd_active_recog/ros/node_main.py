"""Shared `main()` of the package's nodes: init, multi-threaded spin, clean exit."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, NoReturn

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from ..config import checked_value
from ..errors import ConfigError, FdError
from .heap import bound_heap_growth


@dataclass(frozen=True)
class Param:
    """A node parameter: its default (which fixes its type) and an optional range rule."""

    default: Any
    valid: Callable[[Any], bool] | None = None
    rule: str = ""
    description: str = ""
    read_only: bool = False  # read once at start: a change at run time would be ignored, so it is refused


def declare_checked(node, spec: dict[str, Param]) -> None:
    """Declare `spec`'s parameters, check the start values, and refuse bad changes at run time.

    Declared with dynamic typing so that `-p image_timeout:=3` (an integer) is taken as 3.0
    instead of ending the process; the type and range are checked here instead, by one rule.
    """
    for name, p in spec.items():
        # `ros2 param describe` shows the description, the rule and whether it may change.
        node.declare_parameter(name, p.default, ParameterDescriptor(
            description=p.description, additional_constraints=p.rule, read_only=p.read_only, dynamic_typing=True))

    def on_set(params) -> SetParametersResult:
        for prm in params:
            if prm.name in spec:
                try:
                    checked_parameter(spec, prm.name, prm.value)
                except ConfigError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    for name in spec:
        checked_parameter(spec, name, node.get_parameter(name).value)


def checked_parameter(spec: dict[str, Param], name: str, value: Any) -> Any:
    """`value` of parameter `name`, of its default's type and within its rule, else ConfigError."""
    p = spec[name]
    v = checked_value(value, p.default, f"parameter {name!r}")
    try:
        ok = p.valid is None or bool(p.valid(v))
    except (TypeError, ValueError):  # a rule that cannot even read the value
        ok = False
    if not ok:
        raise ConfigError(f"parameter {name!r} must be {p.rule}, got {value!r}")
    return v


class ComputeGate:
    """Holds `spin_node`'s executor while a thread computes, so that the computation has the interpreter to itself.

    A spin already waiting when the hold begins may still take one message; none starts after.

    rclpy's executor runs Python for every message it takes (a wait set, a dispatch, the callback:
    about a millisecond each with 30 Hz image, depth and pose streams). Each time the engine's
    numpy and OpenCV calls release the GIL, the executor's threads take it, and the engine waits
    to get it back: a view that costs 5 ms offline took 50-330 ms in the node. While the gate is
    held, messages wait in their DDS queues (keep-last: at worst the oldest frames of a long
    computation are dropped) and service calls wait their turn.
    """

    def __init__(self) -> None:
        self.open = threading.Event()  # set: the executor may spin
        self.open.set()
        self._holders = 0
        self._lock = threading.Lock()

    @contextmanager
    def held(self) -> Iterator[None]:
        """The executor does not start a spin while this block runs (nested and concurrent holds count)."""
        with self._lock:
            self._holders += 1
            self.open.clear()
        try:
            yield
        finally:
            with self._lock:
                self._holders -= 1
                if self._holders == 0:
                    self.open.set()


# After SIGINT or SIGTERM, how long the node may still spin to answer a call in progress.
DRAIN_SECONDS = 0.8


def spin_while(executor, running: Callable[[], bool], gate: threading.Event | None = None) -> None:
    """Spin `executor` while `running()`, in short spins, starting none while `gate` is clear
    (a node's `spin_gate`, ComputeGate.open)."""
    # Short spins keep the calling thread in Python, where a signal handler runs.
    while running():
        if gate is None or gate.wait(0.1):
            executor.spin_once(timeout_sec=0.1)


def spin_node(factory, args: list[str] | None = None) -> int:
    """Create the node, spin it on a MultiThreadedExecutor, exit cleanly on Ctrl-C, SIGTERM or shutdown.

    The signals are the node's, not rclpy's: rclpy's handler shuts the context down at once, so
    that a service call in progress could never be answered. Here a signal asks the node to stop
    (a node with `request_stop` ends its waits), the executor spins on for at most DRAIN_SECONDS
    while a call is served (`episode_running`), and then everything is destroyed. A bad parameter
    or config at start is one line on stderr and exit status 2.
    """
    bound_heap_growth()  # before the first frame arrives: see heap.py
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            node = factory()
        except FdError as exc:
            print(f"{factory.__name__}: error: {exc}", file=sys.stderr)
            return 2
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        spin_while(executor, lambda: rclpy.ok() and not stop.is_set(), getattr(node, "spin_gate", None))
        if hasattr(node, "request_stop"):
            node.request_stop()
        deadline = time.monotonic() + DRAIN_SECONDS
        while rclpy.ok() and getattr(node, "episode_running", False) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(3):  # send what the last callbacks queued (the service's answer)
            if rclpy.ok():
                executor.spin_once(timeout_sec=0.02)
        # No new callbacks, and time for those in the pool (sensor callbacks take microseconds) to
        # end before the node's handles go: else they fail on a node being destroyed.
        executor.remove_node(node)
        time.sleep(0.05)
        executor.shutdown(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def node_process_main(factory, args: list[str] | None = None) -> NoReturn:
    """A node process's whole life: `spin_node`, then the process ends at once with its status.

    Everything the node holds is released by then (node destroyed, rclpy shut down, which also
    flushes ROS logging). What is skipped is the interpreter's finalisation, which tears down
    every imported module (numpy, scipy, OpenCV, numba, trimesh...) and took 0.7-1.3 s, past the
    1 s in which a node stopped mid-episode must exit.
    """
    rc = spin_node(factory, args)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed or broken pipe: nothing more can be said there
            pass
    try:  # the C library's buffers too (rcutils logging to a piped stdout)
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass
    os._exit(rc)


def child_ros_env(domain: int) -> dict:
    """Environment for a node process on loopback DDS in its own domain, with fast discovery."""
    from ..paths import installed_config

    profile = installed_config("fastdds_fast_discovery.xml")
    env = dict(os.environ)
    # A child that inherits the bootstrap flag without LD_LIBRARY_PATH cannot load rcl: let it bootstrap.
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYOPENGL_PLATFORM=os.environ.get("PYOPENGL_PLATFORM", "egl"), PYTHONUNBUFFERED="1")
    if profile.exists():
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    return env


def stop_node_processes(procs, timeout: float = 10.0) -> None:
    """Stop node processes started in sessions of their own (`start_new_session`): SIGINT to each
    group still running, then SIGKILL to those not gone within `timeout` seconds in all."""
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    deadline = time.monotonic() + timeout
    for p in procs:
        try:
            p.wait(timeout=max(deadline - time.monotonic(), 0.0))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
