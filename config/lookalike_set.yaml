# Look-alike parts: pairs that cast the same silhouette from most of the view sphere and differ
# only from a minority of it, as machined variants do, among everyday distractors. Bench input
# of bench/lookalikes.py, which prints for each pair the share of database views that tell it
# apart: the modulus residual (8) between the two parts' views from one direction above both one
# unit of silhouette cost (sigma_f) and the residual a half-spacing turn of either part makes.
# `pair` names the pair an object belongs to. All parts are closed primitives in metres
# (compound parts touch; hulls are convex):
#   block / block_groove   a groove 8 mm wide and 30 mm deep across a 120 x 60 x 50 mm block
#   bar / bar_fork         a slot 8 mm wide and 50 mm deep in one end of a 40 x 40 x 150 mm bar
#   rod / rod_fork         the same slot in one end of a round rod, 40 mm across
database:
  views: 320
  chi: 0.05
  clusters: 50
  distance: 0.5
objects:
  - name: block
    pair: block
    primitive: {type: box, extents: [0.12, 0.06, 0.05]}
  - name: block_groove
    pair: block
    primitive: {type: compound, parts: [{type: box, extents: [0.07, 0.06, 0.05], offset: [-0.025, 0.0, 0.0]}, {type: box, extents: [0.042, 0.06, 0.05], offset: [0.039, 0.0, 0.0]}, {type: box, extents: [0.008, 0.06, 0.02], offset: [0.014, 0.0, -0.015]}]}
  - name: bar
    pair: bar
    primitive: {type: box, extents: [0.04, 0.04, 0.15]}
  - name: bar_fork
    pair: bar
    primitive: {type: compound, parts: [{type: box, extents: [0.04, 0.04, 0.1], offset: [0, 0, -0.025]}, {type: box, extents: [0.016, 0.04, 0.05], offset: [0.012, 0, 0.05]}, {type: box, extents: [0.016, 0.04, 0.05], offset: [-0.012, 0, 0.05]}]}
  - name: rod
    pair: rod
    primitive: {type: cylinder, radius: 0.02, height: 0.15}
  - name: rod_fork
    pair: rod
    primitive: {type: compound, parts: [{type: cylinder, radius: 0.02, height: 0.1, offset: [0, 0, -0.025]}, {type: hull, points: [[0.004, -0.02, 0.025], [0.004, -0.02, 0.075], [0.00416, -0.01956, 0.025], [0.00416, -0.01956, 0.075], [0.00813, -0.01827, 0.025], [0.00813, -0.01827, 0.075], [0.01176, -0.01618, 0.025], [0.01176, -0.01618, 0.075], [0.01486, -0.01338, 0.025], [0.01486, -0.01338, 0.075], [0.01732, -0.01, 0.025], [0.01732, -0.01, 0.075], [0.01902, -0.00618, 0.025], [0.01902, -0.00618, 0.075], [0.01989, -0.00209, 0.025], [0.01989, -0.00209, 0.075], [0.01989, 0.00209, 0.025], [0.01989, 0.00209, 0.075], [0.01902, 0.00618, 0.025], [0.01902, 0.00618, 0.075], [0.01732, 0.01, 0.025], [0.01732, 0.01, 0.075], [0.01486, 0.01338, 0.025], [0.01486, 0.01338, 0.075], [0.01176, 0.01618, 0.025], [0.01176, 0.01618, 0.075], [0.00813, 0.01827, 0.025], [0.00813, 0.01827, 0.075], [0.00416, 0.01956, 0.025], [0.00416, 0.01956, 0.075], [0.004, 0.02, 0.025], [0.004, 0.02, 0.075], [0.004, -0.0196, 0.025], [0.004, -0.0196, 0.075], [0.004, 0.0196, 0.025], [0.004, 0.0196, 0.075]]}, {type: hull, points: [[-0.004, -0.02, 0.025], [-0.004, -0.02, 0.075], [-0.00416, -0.01956, 0.025], [-0.00416, -0.01956, 0.075], [-0.00813, -0.01827, 0.025], [-0.00813, -0.01827, 0.075], [-0.01176, -0.01618, 0.025], [-0.01176, -0.01618, 0.075], [-0.01486, -0.01338, 0.025], [-0.01486, -0.01338, 0.075], [-0.01732, -0.01, 0.025], [-0.01732, -0.01, 0.075], [-0.01902, -0.00618, 0.025], [-0.01902, -0.00618, 0.075], [-0.01989, -0.00209, 0.025], [-0.01989, -0.00209, 0.075], [-0.01989, 0.00209, 0.025], [-0.01989, 0.00209, 0.075], [-0.01902, 0.00618, 0.025], [-0.01902, 0.00618, 0.075], [-0.01732, 0.01, 0.025], [-0.01732, 0.01, 0.075], [-0.01486, 0.01338, 0.025], [-0.01486, 0.01338, 0.075], [-0.01176, 0.01618, 0.025], [-0.01176, 0.01618, 0.075], [-0.00813, 0.01827, 0.025], [-0.00813, 0.01827, 0.075], [-0.00416, 0.01956, 0.025], [-0.00416, 0.01956, 0.075], [-0.004, 0.02, 0.025], [-0.004, 0.02, 0.075], [-0.004, -0.0196, 0.025], [-0.004, -0.0196, 0.075], [-0.004, 0.0196, 0.025], [-0.004, 0.0196, 0.075]]}]}
  - {name: duck, mesh: 'pybullet_data://duck.obj', size: 0.16, up_axis: y}
  - {name: teddy, mesh: 'pybullet_data://teddy2_VHACD_CHs.obj', size: 0.22, up_axis: y}
  - {name: mug, mesh: 'pybullet_data://objects/mug.obj', size: 0.12, up_axis: z}
