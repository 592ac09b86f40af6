"""The compute gate: while a computation holds it, the node's executor takes no messages; once
it is released, the messages that waited in DDS's queues are delivered."""

import threading
import time

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from fd_active_recog.ros.node_main import ComputeGate, spin_while


def test_holds_nest_and_the_gate_opens_when_the_last_one_ends():
    gate = ComputeGate()
    assert gate.open.is_set()
    with gate.held():
        with gate.held():
            assert not gate.open.is_set()
        assert not gate.open.is_set()
    assert gate.open.is_set()


def test_concurrent_holds_keep_it_closed_until_both_end():
    gate = ComputeGate()
    entered, release = threading.Event(), threading.Event()

    def other():
        with gate.held():
            entered.set()
            release.wait(5)

    t = threading.Thread(target=other)
    t.start()
    entered.wait(5)
    with gate.held():
        pass
    assert not gate.open.is_set()  # the other thread still holds it
    release.set()
    t.join(5)
    assert gate.open.is_set()


def test_the_executor_takes_no_message_while_the_gate_is_held(ros):
    ctx = ros.context
    qos = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
    listener = rclpy.create_node("gate_listener", context=ctx)
    got: list[float] = []
    listener.create_subscription(String, "gate_test", lambda _m: got.append(time.monotonic()), qos)
    pub = ros.node.create_publisher(String, "gate_test", qos)
    executor = MultiThreadedExecutor(num_threads=2, context=ctx)
    executor.add_node(listener)
    gate = ComputeGate()
    stop = threading.Event()
    spinner = threading.Thread(target=spin_while, args=(executor, lambda: not stop.is_set(), gate.open))
    spinner.start()
    try:
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        pub.publish(String(data="before"))
        while not got and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got, "the executor never delivered a message with the gate open"
        with gate.held():
            time.sleep(0.25)  # a spin already waiting may take one more message; then none
            held_from = len(got)
            for k in range(5):
                pub.publish(String(data=str(k)))
                time.sleep(0.05)
            time.sleep(0.3)
            assert len(got) == held_from, "messages were taken while the gate was held"
            released = time.monotonic()
        deadline = time.monotonic() + 5
        while len(got) < held_from + 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(got) == held_from + 5, "the messages that waited were not all delivered"
        assert got[-1] - released < 2.0
    finally:
        stop.set()
        spinner.join(5)
        executor.shutdown(timeout_sec=1)
        listener.destroy_node()


def test_the_recognizer_hands_its_gate_to_spin_node(ros):
    from fd_active_recog.ros.recognizer_node import RecognizerNode

    node = RecognizerNode(context=ros.context)  # no database: it starts, not ready for an episode
    try:
        assert node.spin_gate is node._compute.open and node.spin_gate.is_set()
        with node._compute.held():
            assert not node.spin_gate.is_set()
    finally:
        node.destroy_node()
