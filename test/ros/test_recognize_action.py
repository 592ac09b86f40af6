"""The typed ~/recognize_episode action: its interface package builds with colcon from the
ros-jazzy wheels, and the recognizer serves it beside the Trigger service (feedback per view,
one episode at a time, cancel)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from ros_harness import camera, recognizer

ROOT = Path(__file__).resolve().parents[2]
CLIENT = Path(__file__).with_name("recognize_action_client.py")


@pytest.fixture(scope="module")
def interfaces(tmp_path_factory):
    """The interface package built and installed as colcon does it; the environment that sources it."""
    out = tmp_path_factory.mktemp("interfaces")
    venv = Path(sys.executable).parent.parent
    env = {k: v for k, v in __import__("os").environ.items() if not k.startswith("_ROS_WHEELS")}
    env.update(PATH=f"{venv / 'bin'}:{env.get('PATH', '')}", AMENT_PREFIX_PATH=str(venv), CMAKE_PREFIX_PATH=str(venv))
    done = subprocess.run([str(venv / "bin" / "colcon"), "build", "--base-paths", str(ROOT / "interfaces"),
                           "--build-base", str(out / "build"), "--install-base", str(out / "install"),
                           "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"],
                          cwd=out, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    prefix = out / "install" / "fd_active_recog_interfaces"
    return {"PYTHONPATH": str(next(prefix.glob("lib/python3*/site-packages"))), "LD_LIBRARY_PATH": str(prefix / "lib")}


def _sourced(ros, interfaces):
    env = dict(ros.env)
    for key, value in interfaces.items():
        env[key] = f"{value}:{env[key]}" if env.get(key) else value
    ros.env = env


def _client(ros, mode: str) -> dict:
    done = subprocess.run([sys.executable, str(CLIENT), mode], env=ros.env, capture_output=True, text=True,
                          timeout=150)
    assert done.returncode == 0, done.stdout + done.stderr + ros.logs()
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_goal_runs_an_episode_with_feedback_per_view(ros, world, interfaces):
    _sourced(ros, interfaces)
    camera(ros, world, "duck")
    recognizer(ros, world)
    out = _client(ros, "two")
    assert out["server"] and out["accepted"] and not out["second_accepted"], ros.logs()
    assert out["status"] == "succeeded" and out["result"]["object"] == "duck", (out, ros.logs())
    result = out["result"]
    assert result["views"] == len(result["json"]["views"]) >= 2 and result["frame_id"] == "world"
    assert result["position"] == pytest.approx(result["json"]["object_pose"]["position"])
    assert [f["step"] for f in out["feedback"]] == list(range(result["views"]))
    assert out["feedback"][-1]["best_object"] == "duck"
    ok, doc = ros.trigger()  # the Trigger service still answers
    assert doc["object"] == "duck", ros.logs()


def test_a_cancelled_goal_stops_its_episode(ros, world, interfaces):
    _sourced(ros, interfaces)
    camera(ros, world, "duck", "-p", "motion_delay:=3.0")  # the arm dawdles: the cancel comes mid-episode
    recognizer(ros, world)
    out = _client(ros, "cancel")
    assert out["status"] == "canceled" and "cancelled" in out["result"]["json"]["error"], (out, ros.logs())
    ok, doc = ros.trigger()  # the node is free for the next episode
    assert doc["object"] == "duck", ros.logs()
