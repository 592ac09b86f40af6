"""The recognizer against arm drivers as real cells have them: late, slow, on their own pose clock,
stopping short or not moving at all; shutdown in the middle of an episode; simulated time."""

import itertools
import os
import signal
import time

import numpy as np
import pytest
from ros_harness import camera, recognizer, sim_arm

from fd_active_recog.io.pose_pairing import same_view


def views_of(doc) -> list[np.ndarray]:
    return [np.asarray(v["camera_pose"]["matrix"]) for v in doc.get("views", [])]


def assert_distinct(views):
    for a, b in itertools.combinations(views, 2):
        assert not same_view(a, b), "a view was counted twice"


def assert_each_view_taken_once(ros, obj: str) -> None:
    """One episode: the right object from at least two distinct views, and no request refused (a
    late arm is waited for, not refused)."""
    ok, doc = ros.trigger(timeout=120)
    assert doc.get("object") == obj, (doc, ros.logs())  # an error answer shows its reason
    views = views_of(doc)
    assert len(views) >= 2
    assert_distinct(views)
    assert "not taken" not in ros.logs(), ros.logs()
    for v in doc["views"][:-1]:  # every view but the last was followed by a request
        assert 0 <= v["pose_wait_ms"] <= v["next_view_latency_ms"], v


@pytest.mark.parametrize("delay,pose_rate,stop_short", [(0.0, 30.0, False), (1.5, 30.0, False), (1.5, 0.0, True)],
                         ids=["prompt-30Hz-poses", "late-1.5s-30Hz-poses", "late-stops-short"])
def test_a_late_slow_arm_gives_the_same_answer_with_distinct_views(ros, world, delay, pose_rate, stop_short):
    limits = ["-p", "elevation_max_deg:=40.0"] if stop_short else []
    camera(ros, world, "duck", "-p", f"motion_delay:={delay}", "-p", "move_time:=0.8", "-p", f"pose_rate:={pose_rate}",
           *limits)
    recognizer(ros, world)
    assert_each_view_taken_once(ros, "duck")


def test_an_arm_that_never_moves_is_refused_not_counted(ros, world):
    camera(ros, world, "bunny", "-p", "motion_delay:=60.0")
    recognizer(ros, world, "-p", "motion_start_timeout:=1.0")
    t0 = time.monotonic()
    ok, doc = ros.trigger(timeout=60)
    assert len(doc["views"]) == 1, doc  # the one view there is, counted once
    assert doc["stop_reason"] == "no_reachable_view" and doc["object"] == "bunny", doc
    assert time.monotonic() - t0 < 20
    assert ros.logs().count("next view not taken") == 3


def test_sigint_mid_episode_answers_the_call_and_exits_within_a_second(ros, world):
    camera(ros, world, "bunny", "-p", "motion_delay:=60.0")  # the episode waits at its second view
    proc = recognizer(ros, world, "-p", "motion_start_timeout:=30.0")
    future = ros.trigger(call_async=True)
    deadline = time.monotonic() + 30
    while "next view requested" not in ros.logs() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert "next view requested" in ros.logs(), ros.logs()
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=10)
    exit_s = time.monotonic() - t0
    ok, doc = ros.wait_future(future, timeout=10)
    assert not ok and "shutting down" in doc["error"], doc
    assert exit_s < 1.0, f"exit took {exit_s:.2f} s\n{ros.logs()}"
    assert proc.returncode == 0
    assert "Destroyable" not in ros.logs() and "Traceback" not in ros.logs()


def test_use_sim_time_with_a_clock_publisher(ros, world):
    from rosgraph_msgs.msg import Clock

    from fd_active_recog.ros.qos import COMMAND

    clock = ros.node.create_publisher(Clock, "/clock", COMMAND)
    sim_start, wall_start = 1000.0, time.monotonic()

    def tick():
        t = sim_start + 0.5 * (time.monotonic() - wall_start)  # simulated time at half speed
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = int(t), int((t % 1) * 1e9)
        clock.publish(msg)

    ros.node.create_timer(0.01, tick)
    camera(ros, world, "cube")
    recognizer(ros, world, "-p", "use_sim_time:=true")
    ok, doc = ros.trigger(timeout=120)
    assert doc["object"] == "cube", (doc, ros.logs())
    assert len(doc["views"]) >= 2
    assert_distinct(views_of(doc))


def test_camera_poses_from_tf_need_tf2_ros(ros, world):
    from fd_active_recog.ros import tf_support

    if tf_support.available():  # a ROS install: the TF path is exercised by its own tests there
        pytest.skip("tf2_ros is installed here")
    proc = recognizer(ros, world, "-p", "camera_pose_source:=tf")
    assert proc.wait(timeout=30) == 2
    assert "needs tf2_ros" in ros.logs() and "Traceback" not in ros.logs()


def test_the_simulated_arm_planning_first_with_its_own_pose_clock(ros, world):
    sim_arm(ros, world, "cube", "-p", "motion_delay:=1.0", "-p", "pose_rate:=20.0")
    recognizer(ros, world)
    assert_each_view_taken_once(ros, "cube")
