# Default objects: 19, as in paper A. Sizes are the longest extent in metres; up_axis names
# the mesh axis that points up when the object stands on a table (rotated onto +z).
# `symmetric: true` marks objects whose rotation is not unique (benchmarks skip their
# rotation error and judge them by re-projected IoU).
# The sphere primitive stands for every ball: pybullet's soccerball has the same silhouette
# from every view and only differs in size, so it lives in config/size_set.yaml instead.
database:
  views: 320
  chi: 0.05
  clusters: 50
  distance: 0.5
objects:
  # Paper B's five primitives
  - {name: cone, primitive: {type: cone, radius: 0.05, height: 0.14}, symmetric: true}
  - {name: cube, primitive: {type: cube, size: 0.10}, symmetric: true}
  - {name: cylinder, primitive: {type: cylinder, radius: 0.035, height: 0.16}, symmetric: true}
  - {name: triangular_prism, primitive: {type: triangular_prism, side: 0.10, length: 0.16}, symmetric: true}
  - {name: sphere, primitive: {type: sphere, radius: 0.06}, symmetric: true}
  # Real meshes bundled with pybullet
  - {name: bunny, mesh: "pybullet_data://bunny.obj", size: 0.18, up_axis: z}
  - {name: duck, mesh: "pybullet_data://duck.obj", size: 0.16, up_axis: y}
  - {name: teddy, mesh: "pybullet_data://teddy2_VHACD_CHs.obj", size: 0.22, up_axis: y}
  - {name: mug, mesh: "pybullet_data://objects/mug.obj", size: 0.12, up_axis: z}
  - {name: torus, mesh: "pybullet_data://torus/torus_textured.obj", size: 0.15, up_axis: y, symmetric: true}
  - {name: toy_prism, mesh: "pybullet_data://toys/prism.obj", size: 0.12, up_axis: y, symmetric: true}
  - {name: toy_cylinder, mesh: "pybullet_data://toys/cylinder.obj", size: 0.12, up_axis: y, symmetric: true}
  # Procedurally made objects from pybullet's random_urdfs (every 111th, not hand-picked)
  - {name: random_000, mesh: "pybullet_data://random_urdfs/000/000.obj", size: 0.15}
  - {name: random_111, mesh: "pybullet_data://random_urdfs/111/111.obj", size: 0.15}
  - {name: random_222, mesh: "pybullet_data://random_urdfs/222/222.obj", size: 0.15}
  - {name: random_333, mesh: "pybullet_data://random_urdfs/333/333.obj", size: 0.15}
  - {name: random_444, mesh: "pybullet_data://random_urdfs/444/444.obj", size: 0.15}
  - {name: random_555, mesh: "pybullet_data://random_urdfs/555/555.obj", size: 0.15}
  - {name: random_666, mesh: "pybullet_data://random_urdfs/666/666.obj", size: 0.15}
