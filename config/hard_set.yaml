# Objects whose single views are often ambiguous in object or pose: primitives, near-symmetric
# shapes, look-alikes (a near-cube box, a puck against the cylinder's end) and one pair that
# differs only in size (with the size cue off no silhouette can separate mug and mug_small).
# Used by bench/episodes.py.
database:
  views: 320
  chi: 0.05
  clusters: 50
  distance: 0.5
objects:
  - {name: cone, primitive: {type: cone, radius: 0.05, height: 0.14}, symmetric: true}
  - {name: cube, primitive: {type: cube, size: 0.10}, symmetric: true}
  - {name: box, primitive: {type: box, extents: [0.10, 0.10, 0.13]}, symmetric: true}
  - {name: cylinder, primitive: {type: cylinder, radius: 0.035, height: 0.16}, symmetric: true}
  - {name: puck, primitive: {type: cylinder, radius: 0.06, height: 0.05}, symmetric: true}
  - {name: triangular_prism, primitive: {type: triangular_prism, side: 0.10, length: 0.16}, symmetric: true}
  - {name: sphere, primitive: {type: sphere, radius: 0.06}, symmetric: true}
  - {name: toy_prism, mesh: "pybullet_data://toys/prism.obj", size: 0.12, up_axis: y, symmetric: true}
  - {name: toy_cylinder, mesh: "pybullet_data://toys/cylinder.obj", size: 0.12, up_axis: y, symmetric: true}
  - {name: mug, mesh: "pybullet_data://objects/mug.obj", size: 0.12}
  - {name: mug_small, mesh: "pybullet_data://objects/mug.obj", size: 0.09}
