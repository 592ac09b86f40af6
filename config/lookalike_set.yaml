# Look-alike parts: pairs that cast the same silhouette from most of the view sphere and differ
# only from a minority of it, as machined variants do, among everyday distractors. Bench input
# of bench/lookalikes.py, which prints for each pair the share of database views whose
# silhouettes tell it apart (modulus residual (8) between the two above the residual a 2-degree
# turn of either makes). `pair` names the pair an object belongs to. All parts are closed
# primitives in metres (compound parts touch; hulls are convex):
#   block / block_groove        a groove 14 mm wide, 12 mm deep across the top, off centre
#   bar / bar_slot              a slot 8 mm wide, 20 mm deep across one end of a round bar
#   plate / plate_chamfer       a 15 mm chamfer along one long top edge of a thick plate
#   bracket / bracket_tab       a 12 x 12 x 8 mm tab on the far corner of an L bracket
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
    primitive: {type: compound, parts: [{type: box, extents: [0.08, 0.06, 0.05], offset: [-0.02, 0.0, 0.0]}, {type: box, extents: [0.026, 0.06, 0.05], offset: [0.047, 0.0, 0.0]}, {type: box, extents: [0.014, 0.06, 0.038], offset: [0.027, 0.0, -0.006]}]}
  - name: bar
    pair: bar
    primitive: {type: cylinder, radius: 0.02, height: 0.15}
  - name: bar_slot
    pair: bar
    primitive: {type: compound, parts: [{type: cylinder, radius: 0.02, height: 0.13, offset: [0.0, 0.0, -0.01]}, {type: hull, points: [[0.004, -0.02, 0.055], [0.004, -0.02, 0.075], [0.00563, -0.01919, 0.055], [0.00563, -0.01919, 0.075], [0.01081, -0.01683, 0.055], [0.01081, -0.01683, 0.075], [0.01511, -0.0131, 0.055], [0.01511, -0.0131, 0.075], [0.01819, -0.00831, 0.055], [0.01819, -0.00831, 0.075], [0.0198, -0.00285, 0.055], [0.0198, -0.00285, 0.075], [0.0198, 0.00285, 0.055], [0.0198, 0.00285, 0.075], [0.01819, 0.00831, 0.055], [0.01819, 0.00831, 0.075], [0.01511, 0.0131, 0.055], [0.01511, 0.0131, 0.075], [0.01081, 0.01683, 0.055], [0.01081, 0.01683, 0.075], [0.00563, 0.01919, 0.055], [0.00563, 0.01919, 0.075], [0.004, 0.02, 0.055], [0.004, 0.02, 0.075], [0.004, -0.0196, 0.055], [0.004, -0.0196, 0.075], [0.004, 0.0196, 0.055], [0.004, 0.0196, 0.075]]}, {type: hull, points: [[-0.004, -0.02, 0.055], [-0.004, -0.02, 0.075], [-0.00563, -0.01919, 0.055], [-0.00563, -0.01919, 0.075], [-0.01081, -0.01683, 0.055], [-0.01081, -0.01683, 0.075], [-0.01511, -0.0131, 0.055], [-0.01511, -0.0131, 0.075], [-0.01819, -0.00831, 0.055], [-0.01819, -0.00831, 0.075], [-0.0198, -0.00285, 0.055], [-0.0198, -0.00285, 0.075], [-0.0198, 0.00285, 0.055], [-0.0198, 0.00285, 0.075], [-0.01819, 0.00831, 0.055], [-0.01819, 0.00831, 0.075], [-0.01511, 0.0131, 0.055], [-0.01511, 0.0131, 0.075], [-0.01081, 0.01683, 0.055], [-0.01081, 0.01683, 0.075], [-0.00563, 0.01919, 0.055], [-0.00563, 0.01919, 0.075], [-0.004, 0.02, 0.055], [-0.004, 0.02, 0.075], [-0.004, -0.0196, 0.055], [-0.004, -0.0196, 0.075], [-0.004, 0.0196, 0.055], [-0.004, 0.0196, 0.075]]}]}
  - name: plate
    pair: plate
    primitive: {type: box, extents: [0.1, 0.08, 0.04]}
  - name: plate_chamfer
    pair: plate
    primitive: {type: hull, points: [[-0.05, -0.04, -0.02], [-0.05, -0.04, 0.02], [-0.05, 0.04, -0.02], [-0.05, 0.04, 0.02], [0.05, -0.04, -0.02], [0.05, 0.04, -0.02], [0.035, -0.04, 0.02], [0.035, 0.04, 0.02], [0.05, -0.04, 0.005], [0.05, 0.04, 0.005]]}
  - name: bracket
    pair: bracket
    primitive: {type: compound, parts: [{type: box, extents: [0.1, 0.06, 0.01], offset: [0.0, 0.0, -0.025]}, {type: box, extents: [0.01, 0.06, 0.05], offset: [-0.045, 0.0, 0.005]}]}
  - name: bracket_tab
    pair: bracket
    primitive: {type: compound, parts: [{type: box, extents: [0.1, 0.06, 0.01], offset: [0.0, 0.0, -0.025]}, {type: box, extents: [0.01, 0.06, 0.05], offset: [-0.045, 0.0, 0.005]}, {type: box, extents: [0.012, 0.012, 0.008], offset: [0.044, 0.024, -0.016]}]}
  - {name: duck, mesh: "pybullet_data://duck.obj", size: 0.16, up_axis: y}
  - {name: teddy, mesh: "pybullet_data://teddy2_VHACD_CHs.obj", size: 0.22, up_axis: y}
  - {name: mug, mesh: "pybullet_data://objects/mug.obj", size: 0.12, up_axis: z}
