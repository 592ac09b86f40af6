# ROS parameters of the simulated RX90-like arm with its flange camera:
#   fd-sim-arm --ros-args --params-file config/sim_arm.yaml
# (ros2 run fd_active_recog sim_arm --ros-args --params-file ... in a ROS install)
# `/**` matches the node whatever its name or namespace (-r __node:=..., -r __ns:=...).
/**:
  ros__parameters:
    config: ""                 # objects YAML; empty: the bundled config/objects.yaml
    object: ""                 # empty: a random object of the config
    seed: 0                    # object choice, yaw on the table, sensor noise
    rate: 5.0                  # frames per second (TinyRenderer at 640x480 takes about 0.1 s)
    width: 640
    height: 480
    hfov_deg: 60.0
    noise: 2.0                 # sensor noise sigma, grey levels
    base_xy: [-0.5, 0.0]       # arm base on the table, metres
    joint_speed: 1.5           # rad/s of the fastest joint
    look_distance: 0.45        # a request looks at the point this far along its optical axis
    start_direction: [0.0, 0.5, 0.85]
    motion_delay: 0.0          # s of standing still after a request before moving (an arm that plans first)
    pose_rate: 0.0             # Hz of camera/pose on the arm's own tick; 0: one pose with each image, same stamp
    frame_id: camera_optical
    world_frame: world
    reliable: false            # reliable camera streams (lossless recording); best effort by default
