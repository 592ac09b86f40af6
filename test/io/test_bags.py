"""Bags: segmented crash-tolerant writing, info, offline recognition, replay, and bad bags."""

import json
import os
import signal
import subprocess
import time

import cv2
import numpy as np
import pytest
from ros_harness import BIN, camera, recognizer

from fd_active_recog.active.nbv import camera_pose
from fd_active_recog.active.replay import recognize_bag
from fd_active_recog.cli import main
from fd_active_recog.errors import BagError
from fd_active_recog.geometry.camera import intrinsics_for_fov
from fd_active_recog.geometry.frames import rotation_angle_deg
from fd_active_recog.io.bags import SegmentedBagWriter, bag_info, read_frames, typestore
from fd_active_recog.objects.models import rebuild_models
from fd_active_recog.pipeline import make_engine
from fd_active_recog.silhouette.database import load_database


def serialise(msgtype, **fields):
    store = typestore()
    return store.serialize_cdr(store.types[msgtype](**fields), msgtype)


def header(ns):
    store = typestore()
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="cam")


def pose_msg(ns, T):
    from scipy.spatial.transform import Rotation

    store = typestore()
    P = store.types["geometry_msgs/msg/Pose"]
    Pt = store.types["geometry_msgs/msg/Point"]
    Q = store.types["geometry_msgs/msg/Quaternion"]
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return serialise("geometry_msgs/msg/PoseStamped", header=header(ns),
                     pose=P(position=Pt(x=T[0, 3], y=T[1, 3], z=T[2, 3]), orientation=Q(x=x, y=y, z=z, w=w)))


def info_msg(ns, cam):
    store = typestore()
    roi = store.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return serialise("sensor_msgs/msg/CameraInfo", header=header(ns), height=cam.height, width=cam.width,
                     distortion_model="plumb_bob", d=np.zeros(5), k=cam.K.ravel(), r=np.eye(3).ravel(),
                     p=np.hstack([cam.K, np.zeros((3, 1))]).ravel(), binning_x=0, binning_y=0, roi=roi)


def synthetic_bag(path, storage="mcap", compressed=False, segment_seconds=60.0, frames=12, model=None,
                  bad_frames=(), pose_offset_ns=0, depth=False, bad_depth=()):
    """A bag of rendered frames at 10 Hz of a known object from two camera positions, each held for
    half the frames (0.6 s by default: longer than the settle time); with `depth`, registered
    32FC1 depth images too (`bad_depth`: frames whose depth has an unsupported encoding)."""
    from fd_active_recog.active.episodes import Truth, VirtualCamera
    from fd_active_recog.active.nbv import Reachability

    cam = intrinsics_for_fov(640, 480, 60)
    w = SegmentedBagWriter(path, storage, segment_seconds)
    image_topic = "camera/image_raw/compressed" if compressed else "camera/image_raw"
    w.add_topic(image_topic, "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image")
    w.add_topic("camera/pose", "geometry_msgs/msg/PoseStamped")
    w.add_topic("camera/camera_info", "sensor_msgs/msg/CameraInfo")
    if depth:
        w.add_topic("camera/depth/image_raw", "sensor_msgs/msg/Image")
    vcam = VirtualCamera(Truth(model, np.eye(4)), cam, Reachability(), np.random.default_rng(0),
                         depth_noise=0.0 if depth else None)
    t = 1_700_000_000_000_000_000
    for k in range(frames):
        d = np.array([0.5, 0.3, 0.8]) if k < frames // 2 else np.array([-0.4, 0.5, 0.75])
        image, z, T = vcam.capture_with_depth(camera_pose(np.zeros(3), d / np.linalg.norm(d), 0.45))
        ns = t + k * 100_000_000
        if depth:
            w.write("camera/depth/image_raw", ns, serialise(
                "sensor_msgs/msg/Image", header=header(ns), height=480, width=640,
                encoding="64FC1" if k in bad_depth else "32FC1", is_bigendian=0, step=640 * 4,
                data=np.frombuffer(z.astype(np.float32).tobytes(), np.uint8)))
        w.write("camera/camera_info", ns, info_msg(ns, cam))
        w.write("camera/pose", ns - pose_offset_ns, pose_msg(ns - pose_offset_ns, T))
        if compressed:
            ok, jpg = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            w.write(image_topic, ns, serialise("sensor_msgs/msg/CompressedImage", header=header(ns), format="png",
                                               data=np.frombuffer(jpg.tobytes(), np.uint8)))
        else:
            w.write(image_topic, ns, serialise("sensor_msgs/msg/Image", header=header(ns), height=480, width=640,
                                               encoding="64FC1" if k in bad_frames else "rgb8", is_bigendian=0,
                                               step=640 * 3,
                                               data=np.frombuffer(image.tobytes(), np.uint8)))
    w.close()
    return cam


@pytest.fixture(scope="module")
def bunny_db(world):
    db = load_database(world / "db.npz")
    return db, rebuild_models(db.manifest)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("compressed", [False, True])
def test_offline_recognition_of_a_bag(tmp_path, bunny_db, storage, compressed):
    db, models = bunny_db
    bunny = next(m for m in models if m.name == "bunny")
    synthetic_bag(tmp_path / "b", storage, compressed, segment_seconds=0.0, model=bunny)
    info = bag_info(tmp_path / "b")
    assert info["storage"] == storage and len(info["files"]) >= 2  # one file per segment
    assert sum(t["count"] for t in info["topics"].values()) == 36
    frames, used = read_frames(tmp_path / "b")
    assert len(frames) == 12 and used == []
    # 0.3 s after the start of each still stretch: the first frames taken from a still camera.
    assert [f.still for f in frames] == [False] * 3 + [True] * 3 + [False] * 3 + [True] * 3
    doc = recognize_bag(tmp_path / "b", make_engine(db, models=models))
    assert doc["object"] == "bunny"
    T = np.array(doc["object_pose"]["matrix"])
    assert rotation_angle_deg(T[:3, :3], np.eye(3)) < 10  # the truth is the identity pose
    assert len(doc["views"]) <= 2  # one view per still camera period


def test_registered_depth_goes_with_its_frame_and_a_bad_one_is_skipped(tmp_path, bunny_db):
    db, models = bunny_db
    bunny = next(m for m in models if m.name == "bunny")
    synthetic_bag(tmp_path / "b", model=bunny, depth=True, bad_depth=(4,))
    skipped = []
    frames, _ = read_frames(tmp_path / "b", skipped=skipped)
    assert len(frames) == 12
    assert [f.depth is None for f in frames] == [k == 4 for k in range(12)]
    assert any("depth" in s and "64FC1" in s for s in skipped)
    d = frames[0].depth
    assert d.dtype == np.float32 and np.isnan(d).any() and np.nanmin(d) > 0.3  # NaN where nothing was hit
    without, _ = read_frames(tmp_path / "b", depth_topic=None)
    assert all(f.depth is None for f in without)


@pytest.mark.parametrize("mode", ["FILE", "MESSAGE"])
@pytest.mark.parametrize("storage", ["SQLITE3", "MCAP"])
def test_zstd_compressed_bags_as_ros2_bag_record_writes_them(tmp_path, bunny_db, mode, storage):
    """`ros2 bag record --compression-mode file|message --compression-format zstd`."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer

    db, models = bunny_db
    synthetic_bag(tmp_path / "plain", model=next(m for m in models if m.name == "bunny"))
    w = Writer(tmp_path / "z", version=8, storage_plugin=StoragePlugin[storage])
    w.set_compression(CompressionMode[mode], CompressionFormat.ZSTD)
    w.open()
    with Reader(tmp_path / "plain") as r:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=typestore()) for c in r.connections}
        for c, t, data in r.messages():
            w.write(conns[c.id], t, data)
    w.close()
    frames, _ = read_frames(tmp_path / "z")
    assert len(frames) == 12
    assert recognize_bag(tmp_path / "z", make_engine(db, models=models))["object"] == "bunny"


def test_poses_on_their_own_clock_pair_with_images_taken_standing_still(tmp_path, bunny_db):
    db, models = bunny_db
    synthetic_bag(tmp_path / "o", model=next(m for m in models if m.name == "bunny"), pose_offset_ns=40_000_000)
    frames, _ = read_frames(tmp_path / "o")
    # Poses 40 ms before each image, 100 ms apart: every image is placed between the two poses
    # around it, the last one after the newest pose because the camera stands still there.
    assert len(frames) == 12
    np.testing.assert_allclose(frames[0].T_world_cam, frames[1].T_world_cam, atol=1e-12)
    assert recognize_bag(tmp_path / "o", make_engine(db, models=models))["object"] == "bunny"


def test_one_undecodable_frame_is_skipped_not_fatal(tmp_path, bunny_db):
    db, models = bunny_db
    bunny = next(m for m in models if m.name == "bunny")
    synthetic_bag(tmp_path / "one", model=bunny, bad_frames=(1,))
    skipped = []
    frames, _ = read_frames(tmp_path / "one", skipped=skipped)
    assert len(frames) == 11 and len(skipped) == 1 and "64FC1" in skipped[0]
    synthetic_bag(tmp_path / "all", model=bunny, bad_frames=range(12))
    with pytest.raises(BagError, match=r"among its 12 images \(12 undecodable"):
        read_frames(tmp_path / "all")


def test_bad_bags_give_clear_errors(tmp_path, bunny_db, capsys):
    db, models = bunny_db
    with pytest.raises(BagError, match="not found"):
        bag_info(tmp_path / "missing")
    (tmp_path / "plain").mkdir()
    with pytest.raises(BagError, match="not a readable rosbag2 bag"):
        bag_info(tmp_path / "plain")
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n  version: 9\n")
    with pytest.raises(BagError) as err:
        bag_info(tmp_path / "meta")
    assert "\n" not in str(err.value)
    (tmp_path / "file.mcap").write_bytes(b"\x89MCAP0\r\n garbage")
    with pytest.raises(BagError):
        bag_info(tmp_path / "file.mcap")
    # truncated storage file
    bunny = next(m for m in models if m.name == "bunny")
    synthetic_bag(tmp_path / "t", "mcap", model=bunny)
    f = next((tmp_path / "t").glob("*.mcap"))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(BagError):
        read_frames(tmp_path / "t")
    # a bag without the camera topics, and one whose image topic is not an image
    w = SegmentedBagWriter(tmp_path / "s")
    w.add_topic("chatter", "std_msgs/msg/String")
    w.write("chatter", 1, serialise("std_msgs/msg/String", data="hello"))
    w.close()
    with pytest.raises(BagError, match="has no camera/image_raw"):
        read_frames(tmp_path / "s")
    w = SegmentedBagWriter(tmp_path / "u")
    for topic in ("camera/image_raw", "camera/pose", "camera/camera_info"):
        w.add_topic(topic, "std_msgs/msg/String")
    w.write("camera/image_raw", 1, serialise("std_msgs/msg/String", data="x"))
    w.close()
    with pytest.raises(BagError, match="not an image"):
        read_frames(tmp_path / "u")
    with pytest.raises(BagError, match="unknown message type"):
        SegmentedBagWriter(tmp_path / "v").add_topic("x", "no_pkg/msg/Nothing")
    with pytest.raises(BagError, match="already exists"):
        SegmentedBagWriter(tmp_path / "s")
    for args in (["bag", "info", str(tmp_path / "missing")],
                 ["bag", "recognize", str(tmp_path / "s"), "--db", str(tmp_path / "none.npz")],
                 ["bag", "recognize", str(tmp_path / "plain"), "--db", str(tmp_path / "none.npz")]):
        capsys.readouterr()
        assert main(args) == 2
        err = capsys.readouterr().err
        assert err.startswith("fd-active-recog: error:") and "Traceback" not in err




def start_recorder(ros, out, *extra):
    log = ros.tmp / "recorder.log"
    proc = subprocess.Popen([str(BIN / "fd-active-recog"), "bag", "record", "--out", str(out), "--reliable",
                             "--segment-seconds", "0.5", *extra], env=ros.env, stdout=log.open("w"),
                            stderr=subprocess.STDOUT, start_new_session=True)
    ros.procs.append((proc, log))
    return proc


def test_a_killed_recorder_leaves_a_readable_bag(ros, world):
    camera(ros, world, "bunny", "-p", "reliable:=true")
    rec = start_recorder(ros, ros.tmp / "k")
    time.sleep(4.0)
    os.killpg(rec.pid, signal.SIGKILL)
    rec.wait()
    info = bag_info(ros.tmp / "k")
    assert info["topics"]["/camera/image_raw"]["count"] > 5, ros.logs()
    frames, _ = read_frames(ros.tmp / "k")
    assert len(frames) > 5
    # The publishers' offered QoS is recorded, as `ros2 bag record` does: the camera's is reliable.
    from rosbags.interfaces import QosReliability
    from rosbags.rosbag2 import Reader

    with Reader(ros.tmp / "k") as reader:
        offered = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert [q.reliability for q in offered["/camera/image_raw"]] == [QosReliability.RELIABLE], offered


def test_record_an_episode_then_recognise_offline_and_replay_live(ros, world):
    camera(ros, world, "duck", "-p", "reliable:=true")
    recognizer(ros, world)
    rec = start_recorder(ros, ros.tmp / "ep")
    time.sleep(2.0)
    live_ok, live = ros.trigger()
    assert live["object"] == "duck", ros.logs()
    time.sleep(1.0)
    os.killpg(rec.pid, signal.SIGINT)  # a clean stop
    rec.wait(timeout=10)
    info = bag_info(ros.tmp / "ep")
    assert info["topics"]["/recognizer/steps"]["count"] == len(live["views"])
    assert info["topics"]["/next_view"]["count"] == len(live["views"]) - 1
    # (a) offline, no DDS: the same views give the same object and (nearly) the same pose
    capsys_out = subprocess.run([str(BIN / "fd-active-recog"), "bag", "recognize", str(ros.tmp / "ep"), "--db",
                                 str(world / "db.npz")], env=ros.env, capture_output=True, text=True, check=True)
    offline = json.loads(capsys_out.stdout.strip().splitlines()[-1])
    assert offline["object"] == live["object"]
    T_live, T_off = np.array(live["object_pose"]["matrix"]), np.array(offline["object_pose"]["matrix"])
    assert np.linalg.norm(T_live[:3, 3] - T_off[:3, 3]) < 0.01
    assert rotation_angle_deg(T_live[:3, :3], T_off[:3, :3]) < 5
    # (b) live replay into a fresh recognizer (the camera is gone): same object again
    for proc, _ in list(ros.procs):
        ros.stop(proc)
    # Reliable subscriptions: best effort lost most replayed 900 kB images when the whole suite
    # loaded the machine ("images buffered: 1, poses: 15" within image_timeout).
    recognizer(ros, world, "-p", "reliable:=true")
    # Half speed: a loaded machine (the whole suite on 2 cores) must not make the subscriber miss frames.
    # Looped: the bag cannot obey this recognizer's requests, so a slow step could otherwise wait
    # past the end of the bag for a camera that never settles again.
    player = subprocess.Popen([str(BIN / "fd-active-recog"), "bag", "play", str(ros.tmp / "ep"), "--rate", "0.5",
                               "--loop", "--topics", "camera/image_raw", "camera/pose", "camera/camera_info"],
                              env=ros.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              start_new_session=True)
    time.sleep(1.5)  # the player waits for the recognizer to subscribe, then replays from the start
    ok, replayed = ros.trigger()
    os.killpg(player.pid, signal.SIGINT)
    player.wait(timeout=20)
    assert replayed.get("object") == live["object"], (replayed, ros.logs(), player.stdout.read())


def test_play_with_rate_offset_remap_and_loop(ros, bunny_db):
    import rclpy
    from geometry_msgs.msg import PoseStamped

    db, models = bunny_db
    synthetic_bag(ros.tmp / "p", model=next(m for m in models if m.name == "bunny"), frames=6)  # 0.5 s of poses
    got = []
    ros.node.create_subscription(PoseStamped, "/remapped/pose", lambda m: got.append(time.monotonic()), 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ros.context)
    executor.add_node(ros.node)

    def play(*extra):
        got.clear()
        proc = subprocess.Popen([str(BIN / "fd-active-recog"), "bag", "play", str(ros.tmp / "p"), "--topics",
                                 "camera/pose", "--remap", "camera/pose:=/remapped/pose", *extra], env=ros.env,
                                stdout=subprocess.PIPE, text=True)
        while proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(10):
            executor.spin_once(timeout_sec=0.05)
        return json.loads(proc.stdout.read().strip().splitlines()[-1])

    out = play("--rate", "0.5")
    assert out["published"] == 6 and len(got) == 6
    assert got[-1] - got[0] == pytest.approx(1.0, abs=0.25)  # 0.5 s of bag at half speed
    assert out["timing_error_ms_p95"] < 50
    out = play("--start-offset", "0.3")
    assert out["published"] == 3 and len(got) == 3  # poses at 0.3, 0.4 and 0.5 s
    assert main(["bag", "play", str(ros.tmp / "p"), "--rate", "0"]) == 2


def test_sigterm_closes_the_bag_cleanly(ros, world):
    camera(ros, world, "bunny", "-p", "reliable:=true")
    rec = start_recorder(ros, ros.tmp / "term", "--topics", "camera/image_raw", "camera/pose")
    time.sleep(3.0)
    os.killpg(rec.pid, signal.SIGTERM)
    assert rec.wait(timeout=10) == 0
    summary = json.loads((ros.tmp / "recorder.log").read_text().strip().splitlines()[-1])
    info = bag_info(ros.tmp / "term")
    assert info["topics"]["/camera/image_raw"]["count"] == summary["messages"]["camera/image_raw"] > 0
