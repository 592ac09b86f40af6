# Active recognition (fd-active-recog simulate --params config/active.yaml): stop rules,
# hypothesis costs, next-best-view planning and reachability. These are the defaults.
active:
  max_views: 6
  min_views: 2                # confirm a settled answer from a second view (one silhouette leaves depth loose)
  confidence_margin: 6.0      # stop when the best class leads the next by this much cost
  use_silhouette: true
  use_depth: true             # used when the database was built with --depth and views have depth
  icp: true                   # point-to-plane ICP of the final pose on the depth views
  planner:
    tie_tolerance: 0.1        # energies within 10 % of the best: take the shortest move
    min_separation_deg: 5.0   # never revisit a viewpoint closer than this
    max_pairs_hypotheses: 12
    min_energy: 1.0e-4        # pairs never separated by more from a reachable view are ignored
    confirm_angle_deg: 60.0   # the confirming view: this far from the last one
    move_overhead_m: 0.25     # a move's fixed cost as metres of travel: among the near-best, most energy per (travel + this)
  hypotheses:
    sigma_f: 0.01             # fine residual worth one unit of cost
    sigma_scale: 0.08         # relative scale misfit worth one unit
    sigma_position_deg: 1.5   # centre direction misfit worth one unit
    max_view_cost: 50.0       # one view adds at most this much (robust to a bad view)
    prune_margin: 25.0        # hypotheses this far behind the best are dropped
    max_hypotheses: 24
    duplicate_angle_deg: 12.0
    duplicate_distance: 0.02
    equivalence_energy: 1.2e-6
    new_per_view: 8
    fuse_max_angle_deg: 15.0
    depth_sigma_ratio: 10.0   # a view places the centre this many times worse along its ray than across
    pose_class_deg: 25.0
  recognizer:                 # single-view settings used inside episodes (see recognizer.yaml)
    fine_ratio: 6.0
    fine_floor: 0.02
    max_candidates: 20
  reachability:               # camera directions from the object centre the arm can reach
    elevation_min_deg: 10.0
    elevation_max_deg: 85.0
    azimuth_min_deg: -180.0
    azimuth_max_deg: 180.0
    distance: 0.45
  segmentation_check:         # a later view's region must agree with a leading hypothesis' predicted silhouette
    enabled: true             # (needs the meshes); a region that does not is no evidence (flag segmentation_disagrees)
    hypotheses: 8
    min_overlap: 0.5          # IoU with a prediction moved onto the region's centroid and area
    max_offset: 2.0           # centroid offset, in the prediction's equivalent radii
    max_area_ratio: 4.0
  final_refine: true          # refine the result's pose on the seen silhouettes (needs the meshes)
  refine:
    rotation_step_deg: 4.0
    translation_step: 0.006
    levels: 4
    max_evaluations: 400
