"""Writes a bag of rendered frames of the default objects (for the offline throughput figure)."""

from __future__ import annotations

import numpy as np

from fd_active_recog.active.episodes import random_truth
from fd_active_recog.geometry.camera import intrinsics_for_fov
from fd_active_recog.io.bags import SegmentedBagWriter, typestore
from fd_active_recog.objects.models import rebuild_models
from fd_active_recog.objects.scenes import SceneRenderer, random_pose


def write_stream(path, db, frames: int = 100) -> None:
    store = typestore()
    T_ = store.types
    cam = intrinsics_for_fov(640, 480, 60)
    models = rebuild_models(db.manifest)
    rng = np.random.default_rng(0)
    renderer = SceneRenderer(cam)
    w = SegmentedBagWriter(path, "mcap", 5.0)
    for topic, kind in (("camera/image_raw", "sensor_msgs/msg/Image"), ("camera/pose", "geometry_msgs/msg/PoseStamped"),
                        ("camera/camera_info", "sensor_msgs/msg/CameraInfo")):
        w.add_topic(topic, kind)
    for k in range(frames):
        m = models[k % len(models)]
        truth = random_truth(m, rng)
        scene = renderer.render(m, random_pose(rng, cam) @ truth.T_world_centred, rng)
        ns = 1_700_000_000_000_000_000 + k * 33_000_000
        hdr = T_["std_msgs/msg/Header"](stamp=T_["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                        frame_id="cam")
        img = T_["sensor_msgs/msg/Image"](header=hdr, height=480, width=640, encoding="rgb8", is_bigendian=0,
                                          step=1920, data=np.frombuffer(scene.image.tobytes(), np.uint8))
        pose = T_["geometry_msgs/msg/PoseStamped"](header=hdr, pose=T_["geometry_msgs/msg/Pose"](
            position=T_["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
            orientation=T_["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
        roi = T_["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        info = T_["sensor_msgs/msg/CameraInfo"](header=hdr, height=480, width=640, distortion_model="plumb_bob",
                                                d=np.zeros(5), k=cam.K.ravel(), r=np.eye(3).ravel(),
                                                p=np.hstack([cam.K, np.zeros((3, 1))]).ravel(), binning_x=0,
                                                binning_y=0, roi=roi)
        w.write("camera/camera_info", ns, store.serialize_cdr(info, "sensor_msgs/msg/CameraInfo"))
        w.write("camera/pose", ns, store.serialize_cdr(pose, "geometry_msgs/msg/PoseStamped"))
        w.write("camera/image_raw", ns, store.serialize_cdr(img, "sensor_msgs/msg/Image"))
    w.close()
