# ROS parameters of the virtual camera node (a rendered camera around one known object):
#   fd-virtual-camera --ros-args --params-file config/virtual_camera.yaml
# `/**` matches the node whatever its name or namespace (-r __node:=..., -r __ns:=...).
/**:
  ros__parameters:
    config: ""                # objects YAML; empty: the bundled config/objects.yaml
    object: ""                # empty: a random object of the config
    seed: 0                   # object choice and orientation
    rate: 10.0                # frames per second
    encoding: rgb8            # rgb8 or bgr8
    width: 640
    height: 480
    hfov_deg: 60.0
    noise: 3.0
    distance: 0.45            # m from the object centre
    start_direction: [0.5, 0.3, 0.8]
    elevation_min_deg: 10.0   # reachable viewpoints: requests outside go to the nearest inside
    elevation_max_deg: 85.0
    motion_delay: 0.0         # s of standing still after a request before moving (an arm that plans first)
    move_time: 0.0            # s a move takes; 0: the camera jumps to the request
    pose_rate: 0.0            # Hz of camera/pose on its own tick; 0: one pose with each image, same stamp
    frame_id: camera_optical
    world_frame: world
    reliable: false           # reliable camera streams (lossless recording); best effort by default
