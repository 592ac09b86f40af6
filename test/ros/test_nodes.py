"""End-to-end over real DDS: the recognizer node and the virtual camera node as separate processes."""

import array
import time
from pathlib import Path

import numpy as np
import pytest
from ros_harness import camera, recognizer, sim_arm

from fd_active_recog.objects.models import load_objects_config


@pytest.mark.parametrize("obj,planner", [("bunny", "nbv"), ("duck", "random"), ("cube", "fixed")])
def test_full_episode(ros, world, obj, planner):
    camera(ros, world, obj)
    recognizer(ros, world, "-p", f"planner:={planner}")
    ok, doc = ros.trigger()
    assert doc["object"] == obj, ros.logs()
    assert ok == doc["success"]
    T = np.array(doc["object_pose"]["matrix"])
    assert T.shape == (4, 4) and len(doc["object_pose"]["orientation"]) == 4
    # the object's centre sits at the world origin in the virtual camera's world

    model = next(m for m in load_objects_config(world / "objects.yaml")[0] if m.name == obj)
    assert np.linalg.norm(T[:3, :3] @ model.centre + T[:3, 3]) < 0.02
    assert doc["views"] and all("camera_pose" in v for v in doc["views"])
    assert doc["stop_reason"] and "timings_ms" in doc


def test_second_trigger_is_refused_and_no_image_is_reported(ros, world):
    recognizer(ros, world, "-p", "image_timeout:=3.0")  # no camera running
    first = ros.trigger(call_async=True)
    time.sleep(0.5)
    ok, doc = ros.trigger()
    assert not ok and doc["success"] is False and "already running" in doc["error"]
    ok, doc = ros.wait_future(first)
    assert not ok and "no image with a matching camera pose" in doc["error"]
    ok, doc = ros.trigger()  # still serving
    assert not ok and "no image" in doc["error"]


def test_missing_database(ros, world, tmp_path):
    camera(ros, world, "bunny")
    ros.start("fd-recognizer", "-p", f"database:={tmp_path / 'nope.npz'}")
    ok, doc = ros.trigger()
    assert not ok and "database not found" in doc["error"]


def test_parameters_are_typed_and_checked(ros, world):
    """`-p image_timeout:=3` (an integer) is taken as 3 s; out-of-range values stop the node with
    one line at start and are refused at run time."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    recognizer(ros, world, "-p", "image_timeout:=2")  # no camera running
    ok, doc = ros.trigger()
    assert not ok and "within 2.0 s" in doc["error"], ros.logs()
    client = ros.node.create_client(SetParameters, "/recognizer/set_parameters")
    assert client.wait_for_service(timeout_sec=10)
    value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=0)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name="settle_speed", value=value)]))
    import rclpy

    executor = rclpy.executors.SingleThreadedExecutor(context=ros.context)
    executor.add_node(ros.node)
    deadline = time.monotonic() + 20
    while not future.done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    executor.remove_node(ros.node)
    result = future.result().results[0]
    assert not result.successful and "settle_speed" in result.reason
    # A parameter read once at start is read-only: a change would be ignored, so it is refused.
    value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name="reliable", value=value)]))
    executor.add_node(ros.node)
    deadline = time.monotonic() + 20
    while not future.done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    executor.remove_node(ros.node)
    assert not future.result().results[0].successful

    for bad in ("settle_speed:=0", "planner:=best", "move_timeout:=-1", "seed:=abc"):
        proc = recognizer(ros, world, "-p", bad)
        assert proc.wait(timeout=30) == 2, bad
        lines = [ln for ln in ros.logs().splitlines() if "error:" in ln]
        assert lines and bad.split(":=")[0] in lines[-1] and "Traceback" not in ros.logs()


def test_image_of_another_size_than_camera_info(ros, world):
    publish_frames(ros, "rgb8", np.full((240, 320, 3), 70, np.uint8), info_size=(640, 480))
    recognizer(ros, world)
    ok, doc = ros.trigger()
    assert not ok and "image is 320x240 but camera_info says 640x480" in doc["error"], ros.logs()


def test_poses_stamped_on_their_own_tick_are_paired_while_the_camera_is_still(ros, world):
    """An arm driver may stamp its poses on its own clock: no pose shares an image's stamp."""
    publish_frames(ros, "rgb8", np.full((480, 640, 3), 70, np.uint8), pose_offset_ns=40_000_000)
    recognizer(ros, world, "-p", "image_timeout:=4.0")
    ok, doc = ros.trigger()
    assert doc.get("stop_reason") == "no_object", (doc, ros.logs())  # paired, then judged: no object


def publish_frames(ros, encoding: str, pixels: np.ndarray, seconds: float = 4.0,
                   info_size: tuple[int, int] | None = None, pose_offset_ns: int = 0):
    """Publish images of a given encoding with matching poses and camera_info from the test process."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import CameraInfo, Image

    from fd_active_recog.active.nbv import camera_pose
    from fd_active_recog.geometry.camera import intrinsics_for_fov
    from fd_active_recog.ros.conversions import intrinsics_to_camera_info, pose_stamped
    from fd_active_recog.ros.qos import SENSOR

    node = ros.node
    pubs = (node.create_publisher(Image, "camera/image_raw", SENSOR),
            node.create_publisher(CameraInfo, "camera/camera_info", SENSOR),
            node.create_publisher(PoseStamped, "camera/pose", SENSOR))
    cam = intrinsics_for_fov(*(info_size or (pixels.shape[1], pixels.shape[0])), 60)
    T = camera_pose(np.zeros(3), np.array([0, 0, 1.0]), 0.45)

    def tick():
        stamp = node.get_clock().now().to_msg()
        img = Image(height=pixels.shape[0], width=pixels.shape[1], encoding=encoding,
                    step=pixels.shape[1] * (pixels.shape[2] if pixels.ndim == 3 else 1))
        img.header.stamp = stamp
        img.data = array.array("B", pixels.tobytes())
        pubs[1].publish(intrinsics_to_camera_info(cam, "cam", stamp))
        if pose_offset_ns:
            t = node.get_clock().now().nanoseconds - pose_offset_ns
            pubs[2].publish(pose_stamped(T, "world", Time(sec=t // 10**9, nanosec=t % 10**9)))
        else:
            pubs[2].publish(pose_stamped(T, "world", stamp))
        pubs[0].publish(img)

    return node.create_timer(0.1, tick)


def test_wrong_encoding_is_a_clear_failure(ros, world):
    publish_frames(ros, "nv12", np.zeros((480, 640, 2), np.uint8))
    recognizer(ros, world)
    ok, doc = ros.trigger()
    assert not ok and "unsupported image encoding 'nv12'" in doc["error"]


def test_image_without_an_object(ros, world):
    publish_frames(ros, "rgb8", np.full((480, 640, 3), 70, np.uint8))
    recognizer(ros, world)
    ok, doc = ros.trigger()
    assert not ok and doc["stop_reason"] == "no_object" and doc["object"] is None


def test_remapped_topics_and_parameter_file(ros, world, tmp_path):
    # The shipped file with the database filled in: its `/**` key matches the node by any name.
    shipped = (Path(__file__).resolve().parents[2] / "config" / "recognizer_node.yaml").read_text()
    params = tmp_path / "rec.yaml"
    params.write_text(shipped.replace('database: ""', f"database: {world / 'db.npz'}"))
    remaps = ["-r", "camera/image_raw:=/cam0/image", "-r", "camera/pose:=/cam0/pose",
              "-r", "camera/camera_info:=/cam0/info", "-r", "next_view:=/arm/goal"]
    camera(ros, world, "cone", *remaps, wait_topic="/cam0/pose")
    ros.start("fd-recognizer", "--params-file", str(params), *remaps)
    ok, doc = ros.trigger()
    assert doc["object"] == "cone", ros.logs()


def test_dead_camera_then_restarted(ros, world):
    cam = camera(ros, world, "bunny")
    recognizer(ros, world, "-p", "image_timeout:=2.0")
    ok, doc = ros.trigger()
    assert doc["object"] == "bunny"
    ros.stop(cam)
    time.sleep(0.5)
    ok, doc = ros.trigger()
    assert not ok and "no image" in doc["error"]
    camera(ros, world, "bunny")
    ok, doc = ros.trigger()
    assert doc["object"] == "bunny", ros.logs()


def test_outputs_are_published(ros, world):
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import Image
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from fd_active_recog.ros.qos import COMMAND

    got = {"debug": [], "pose": [], "steps": [], "markers": []}
    # Reliable, as published: a best-effort reader loses large images on a loaded machine.
    ros.node.create_subscription(Image, "/recognizer/debug_image", lambda m: got["debug"].append(m), COMMAND)
    ros.node.create_subscription(PoseStamped, "/recognizer/object_pose", lambda m: got["pose"].append(m), COMMAND)
    ros.node.create_subscription(String, "/recognizer/steps", lambda m: got["steps"].append(m), COMMAND)
    ros.node.create_subscription(MarkerArray, "/recognizer/hypotheses", lambda m: got["markers"].append(m), COMMAND)
    camera(ros, world, "duck")
    recognizer(ros, world)
    time.sleep(1.0)  # let the subscriptions be discovered before the episode
    ok, doc = ros.trigger()
    deadline = time.monotonic() + 10  # a loaded machine delivers late, not never
    import rclpy

    executor = rclpy.executors.SingleThreadedExecutor(context=ros.context)
    executor.add_node(ros.node)
    while time.monotonic() < deadline and not all(got.values()):
        executor.spin_once(timeout_sec=0.1)
    executor.remove_node(ros.node)
    assert got["steps"] and got["markers"] and got["pose"] and got["debug"], {k: len(v) for k, v in got.items()}
    assert got["pose"][-1].header.frame_id == "world"
    assert got["debug"][-1].encoding == "rgb8" and got["debug"][-1].width == 640
    # Markers replace the last step's; the result is stamped with the last view's image.
    assert got["markers"][-1].markers[0].action == got["markers"][-1].markers[0].DELETEALL
    stamp = got["pose"][-1].header.stamp
    assert stamp.sec * 10**9 + stamp.nanosec == doc["views"][-1]["stamp_ns"]
    # Latched: a subscriber that joins after the episode still gets its answer.
    from fd_active_recog.ros.qos import RESULT

    late = []
    ros.node.create_subscription(PoseStamped, "/recognizer/object_pose", late.append, RESULT)
    executor.add_node(ros.node)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not late:
        executor.spin_once(timeout_sec=0.1)
    executor.remove_node(ros.node)
    assert late and late[0].header.stamp == stamp


@pytest.mark.parametrize("obj,planner", [("bunny", "nbv"), ("duck", "random")])
def test_episode_with_the_simulated_arm(ros, world, obj, planner):
    sim_arm(ros, world, obj)
    recognizer(ros, world, "-p", f"planner:={planner}")
    ok, doc = ros.trigger(timeout=120)
    assert doc["object"] == obj, ros.logs()
    # every view was interpreted with the pose the arm really reached
    assert all(np.array(v["camera_pose"]["matrix"]).shape == (4, 4) for v in doc["views"])


def test_arm_restarted_mid_episode(ros, world):
    arm = sim_arm(ros, world, "cube")
    recognizer(ros, world, "-p", "move_timeout:=30.0")
    future = ros.trigger(call_async=True)
    time.sleep(2.0)  # the episode is under way
    ros.stop(arm)
    time.sleep(1.0)
    sim_arm(ros, world, "cube", wait=False)
    ok, doc = ros.wait_future(future, timeout=120)
    assert "error" in doc or doc["object"] == "cube", ros.logs()  # an answer, not a hang
    ok, doc = ros.trigger(timeout=120)  # and the recognizer serves the next episode
    assert doc["object"] == "cube", ros.logs()


def test_the_demo_command(tmp_path):
    """The README's main job: arm and recognizer as separate processes, one episode, a picture."""
    import json
    import subprocess

    from ros_harness import BIN, ros_env

    env = ros_env(0)
    env["FD_ACTIVE_RECOG_CACHE"] = str(tmp_path / "cache")
    out = subprocess.run([str(BIN / "fd-active-recog"), "demo", "--object", "cube", "--seed", "2",
                          "--picture", str(tmp_path / "episode.png")], env=env, capture_output=True, text=True,
                         timeout=600)
    verdict = json.loads(out.stdout.strip().splitlines()[-1])
    assert verdict["truth"] == "cube" and verdict["recognised"] == "cube", out.stdout + out.stderr
    assert out.returncode == 0
    import cv2

    picture = cv2.imread(str(tmp_path / "episode.png"))
    assert picture is not None and picture.shape[1] >= 480 * verdict["views"]


def test_sim_arm_parameter_file_and_unreachable_request(ros, world, tmp_path):
    """A request the arm cannot reach is moved to the nearest reachable pose, and the pose
    reported with the images is the one reached."""
    from geometry_msgs.msg import PoseStamped

    from fd_active_recog.active.nbv import camera_pose
    from fd_active_recog.ros.conversions import pose_stamped, pose_to_matrix
    from fd_active_recog.ros.qos import COMMAND, SENSOR

    params = tmp_path / "arm.yaml"
    params.write_text(f"sim_arm:\n  ros__parameters:\n    config: {world / 'objects.yaml'}\n    object: cone\n"
                      "    rate: 5.0\n")
    ros.start("fd-sim-arm", "--params-file", str(params))
    ros.wait_for_message("/camera/pose", PoseStamped)
    poses = []
    ros.node.create_subscription(PoseStamped, "/camera/pose", lambda m: poses.append(pose_to_matrix(m.pose)), SENSOR)
    pub = ros.node.create_publisher(PoseStamped, "/next_view", COMMAND)
    far = camera_pose(np.zeros(3), np.array([1.0, 0.0, 0.05]) / np.linalg.norm([1.0, 0.0, 0.05]), 0.45)
    import rclpy

    executor = rclpy.executors.SingleThreadedExecutor(context=ros.context)
    executor.add_node(ros.node)
    time.sleep(0.5)
    pub.publish(pose_stamped(far, "world", ros.node.get_clock().now().to_msg()))
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
        if len(poses) > 25 and np.allclose(poses[-1], poses[-5], atol=1e-4):
            break
    executor.remove_node(ros.node)
    final = poses[-1]
    assert np.linalg.norm(final[:3, 3] - far[:3, 3]) > 0.05  # it did not get there ...
    look_far = far[:3, 3] + 0.45 * far[:3, 2]
    look_final = final[:3, 3] + 0.45 * final[:3, 2]
    assert np.linalg.norm(look_far - look_final) < 0.03  # ... but looks at the same point


def test_max_views_and_reachability_as_node_parameters(ros, world):
    camera(ros, world, "bunny")
    proc = recognizer(ros, world, "-p", "max_views:=1")
    ok, doc = ros.trigger()
    assert doc["object"] and len(doc["views"]) == 1, ros.logs()  # min_views 2 would take two
    ros.stop(proc)
    recognizer(ros, world, "-p", "reachability.elevation_min_deg:=80.0", "-p", "reachability.elevation_max_deg:=20.0")
    ok, doc = ros.trigger()
    assert not ok and "node parameters" in doc["error"] and "reachability" in doc["error"], ros.logs()


def test_qos_overrides_set_a_topic_s_policies(ros, world):
    from rclpy.qos import ReliabilityPolicy

    recognizer(ros, world, "-p", "qos_overrides./camera/image_raw.subscription.reliability:=reliable")
    deadline, seen = time.monotonic() + 20, {}
    while time.monotonic() < deadline and len(seen) < 2:
        seen = {topic: i.qos_profile.reliability for topic in ("/camera/image_raw", "/camera/camera_info")
                for i in ros.node.get_subscriptions_info_by_topic(topic) if i.node_name == "recognizer"}
        time.sleep(0.2)
    assert seen == {"/camera/image_raw": ReliabilityPolicy.RELIABLE,
                    "/camera/camera_info": ReliabilityPolicy.BEST_EFFORT}, ros.logs()
