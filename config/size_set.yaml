# Objects that differ mainly in size: shape alone cannot tell them apart, the size cue
# (known camera-object distance) must. Used by bench/single_view.py.
database:
  views: 320
  chi: 0.05
  clusters: 50
  distance: 0.5
objects:
  - {name: ball_06, primitive: {type: sphere, radius: 0.03}, symmetric: true}
  - {name: ball_10, primitive: {type: sphere, radius: 0.05}, symmetric: true}
  - {name: ball_14, primitive: {type: sphere, radius: 0.07}, symmetric: true}
  - {name: soccerball, mesh: "pybullet_data://soccerball.obj", size: 0.22, symmetric: true}
  - {name: mug_s, mesh: "pybullet_data://objects/mug.obj", size: 0.08}
  - {name: mug_m, mesh: "pybullet_data://objects/mug.obj", size: 0.12}
  - {name: mug_l, mesh: "pybullet_data://objects/mug.obj", size: 0.17}
