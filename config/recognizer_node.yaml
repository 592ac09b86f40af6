# ROS parameters of the recognizer node:
#   fd-recognizer --ros-args --params-file config/recognizer_node.yaml
# (ros2 run fd_active_recog recognizer --ros-args --params-file ... in a ROS install)
recognizer:
  ros__parameters:
    database: ""              # database file from fd-active-recog build-db (required)
    params_file: ""           # active-recognition parameters (config/active.yaml); empty: defaults
    planner: nbv              # nbv, random or fixed
    seed: 0
    world_frame: world
    image_timeout: 5.0        # s to wait for the first image with a matching camera pose
    move_timeout: 20.0        # s to wait for the camera to stand still at a requested view
    settle_frames: 2          # consecutive still frames that mean the arm has arrived (or stopped short)
    settle_translation: 0.002 # m
    settle_rotation_deg: 0.5
    pair_tolerance: 0.001     # s between an image's stamp and its camera pose's stamp
    pair_window: 0.2          # s: an image with no pose of its stamp takes the pose of a still stretch around it
    refine_pose: true         # refine the final pose on the seen silhouettes (meshes from the database)
    reliable: false           # reliable sensor subscriptions (lossless from `bag play`; only reliable publishers match)
