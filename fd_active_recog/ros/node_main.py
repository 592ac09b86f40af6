"""Shared `main()` of the package's nodes: init, multi-threaded spin, clean exit."""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor


def spin_node(factory, args: list[str] | None = None) -> int:
    """Create the node, spin it on a MultiThreadedExecutor, exit cleanly on Ctrl-C or shutdown."""
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    try:
        node = factory()
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def child_ros_env(domain: int) -> dict:
    """Environment for a node process on loopback DDS in its own domain, with fast discovery."""
    import os
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent.parent
    profile = root / "config" / "fastdds_fast_discovery.xml"
    if not profile.exists():
        profile = Path(sys.prefix) / "share" / "fd_active_recog" / "config" / "fastdds_fast_discovery.xml"
    env = dict(os.environ)
    # A child that inherits the bootstrap flag without LD_LIBRARY_PATH cannot load rcl: let it bootstrap.
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYOPENGL_PLATFORM=os.environ.get("PYOPENGL_PLATFORM", "egl"), PYTHONUNBUFFERED="1")
    if profile.exists():
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    return env
