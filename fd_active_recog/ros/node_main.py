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
