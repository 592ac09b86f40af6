# Held-out objects: 19 meshes of pybullet_data that are not among the default objects and were
# never looked at while designing the defaults. A check that nothing is tuned
# to the default objects:
#   .venv/bin/python bench/single_view.py --objects config/heldout_set.yaml --seed 11 --views 320 \
#       --chi 0.05 --skip-size-set --skip-baselines --skip-hard-set
# Sizes are the longest extent in metres. `jenga.obj` is a unit cube (the URDF scales it) and
# `domino.obj` a thin slab; both are symmetric, but they are not marked, so the benchmark's
# rotation errors include their symmetric copies.
database: {views: 320, chi: 0.05, clusters: 50, distance: 0.5}
objects:
  - {name: lego, mesh: "pybullet_data://lego/lego.obj", size: 0.12}
  - {name: domino, mesh: "pybullet_data://domino/domino.obj", size: 0.12}
  - {name: jenga, mesh: "pybullet_data://jenga/jenga.obj", size: 0.15}
  - {name: chassis, mesh: "pybullet_data://laikago/chassis.obj", size: 0.2}
  - {name: hip_motor, mesh: "pybullet_data://laikago/hip_motor.obj", size: 0.12}
  - {name: lower_leg, mesh: "pybullet_data://laikago/lower_leg3.obj", size: 0.2}
  - {name: upper_leg, mesh: "pybullet_data://laikago/upper_leg_left.obj", size: 0.2}
  - {name: random_050, mesh: "pybullet_data://random_urdfs/050/050.obj", size: 0.15}
  - {name: random_161, mesh: "pybullet_data://random_urdfs/161/161.obj", size: 0.15}
  - {name: random_272, mesh: "pybullet_data://random_urdfs/272/272.obj", size: 0.15}
  - {name: random_383, mesh: "pybullet_data://random_urdfs/383/383.obj", size: 0.15}
  - {name: random_494, mesh: "pybullet_data://random_urdfs/494/494.obj", size: 0.15}
  - {name: random_605, mesh: "pybullet_data://random_urdfs/605/605.obj", size: 0.15}
  - {name: random_716, mesh: "pybullet_data://random_urdfs/716/716.obj", size: 0.15}
  - {name: random_827, mesh: "pybullet_data://random_urdfs/827/827.obj", size: 0.15}
  - {name: random_938, mesh: "pybullet_data://random_urdfs/938/938.obj", size: 0.15}
  - {name: random_077, mesh: "pybullet_data://random_urdfs/077/077.obj", size: 0.15}
  - {name: random_188, mesh: "pybullet_data://random_urdfs/188/188.obj", size: 0.15}
  - {name: random_299, mesh: "pybullet_data://random_urdfs/299/299.obj", size: 0.15}
