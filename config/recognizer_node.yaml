# ROS parameters of the recognizer node:
#   fd-recognizer --ros-args --params-file config/recognizer_node.yaml
# (ros2 run fd_active_recog recognizer --ros-args --params-file ... in a ROS install)
# `/**` matches the node whatever its name or namespace (-r __node:=..., -r __ns:=...).
/**:
  ros__parameters:
    database: ""              # database file from fd-active-recog build-db (required)
    params_file: ""           # active-recognition parameters (config/active.yaml); empty: defaults
    planner: nbv              # nbv, random or fixed
    seed: 0
    world_frame: world
    image_timeout: 5.0        # s to wait for the first image with a matching camera pose
    move_timeout: 20.0        # s to wait for the camera to arrive, and stand still, at a requested view
    motion_start_timeout: 5.0 # s for the camera to start moving after next_view (else: refused, out of reach)
    settle_time: 0.3          # s the camera must have been still before an image counts as a view ...
    settle_speed: 0.01        # ... slower than this (m/s) ...
    settle_angular_speed_deg: 2.5  # ... and turning slower than this (deg/s)
    pair_tolerance: 0.001     # s between an image's stamp and its camera pose's stamp
    pair_window: 0.2          # s: an image with no pose of its stamp takes the pose interpolated between the
                              # poses around it, when both lie this close
    refine_pose: true         # refine the final pose: silhouettes, then ICP on depth (meshes from the database)
    # Unset by default (then params_file's active.max_views and active.reachability hold); set any to override:
    # max_views: 6
    # reachability.elevation_min_deg: 10.0
    # reachability.elevation_max_deg: 85.0
    # reachability.azimuth_min_deg: -180.0
    # reachability.azimuth_max_deg: 180.0
    # reachability.distance: 0.45
    camera_pose_source: topic # topic (camera/pose) or tf (world_frame <- the image's frame_id; needs tf2_ros)
    object_frame: recognized_object  # TF frame of the recognised object, where tf2_ros is installed; "": none
    image_transport: raw      # raw (camera/image_raw) or compressed (camera/image_raw/compressed): one stream
    rectified: false          # an image_rect stream: take camera_info's P as K, no distortion
    reliable: false           # reliable sensor subscriptions (lossless from `bag play`; only reliable publishers match)
    use_depth: true           # camera/depth/image_raw (registered: the image's size and stamp), when the database has depth
    depth_timeout: 0.5        # s to wait for a view's depth image before going on without it
    class_model: ""           # model folder from fd-active-recog classes build: ~/recognize also answers the class;
                              # with database "", each episode is over class hypotheses (the class cue alone)
    class_fit: true           # fit each class's mesh in pose and camera (~0.5 s a class query); false: grid templates only
