# Single-view recognizer parameters (fd-active-recog recognize --params config/recognizer.yaml).
# These are the defaults; bench/single_view.py measured them. Scores are normalised (0 = perfect).
recognizer:
  segmentation:
    method: border        # border (background = median border colour), otsu, or fixed
    blur_sigma: 1.0       # Gaussian pre-filter, pixels
    min_contrast: 20.0    # never threshold the colour distance below this (grey levels)
    threshold: 127.0      # for method: fixed
    dark_object: false    # for otsu/fixed: object darker than the background
    open_radius: 1        # morphological opening against speckle, pixels
    min_area_px: 400.0    # smaller silhouettes are flagged too_small
    border_margin_px: 1
  use_clusters: true      # discrimination by k-means clusters (criteria 1 and 2)
  epsilon: 0.02           # criterion 2 margin in the 3-modulus space
  identify_ratio: 3.0     # candidates: J <= identify_ratio * J_best + identify_floor (with --distance,
                          # J plus the size penalty below, on both sides)
  identify_floor: 0.002
  max_pose_candidates: 48
  views_per_object: 8     # at most this many views of one object enter the pose step
  fine_ratio: 2.0         # candidate set: cost <= fine_ratio * cost_best + fine_floor
  fine_floor: 0.001
  size_weight: 1.0        # with --distance: cost += size_weight * log(size ratio)^2
  size_tolerance: 0.25    # with --distance: |log(size ratio)| above this rejects a view
  refine: true            # blend the pose with neighbouring views
  refine_max_angle_deg: 30.0
  refine_objects: 2
  pose_class_deg: 20.0    # poses further apart than this are distinct (ambiguity)
  max_candidates: 30      # a cap on candidate views; fine_ratio defines the set (10 cut off 1 % of true objects)
  verify:                 # mesh fits of an ambiguous view's leading objects (needs the meshes; --no-verify)
    enabled: true
    cost_ratio: 2.5       # verify when the runner-up object's cost is within this factor of the best
    objects: 5            # leading objects that get a coarse fit
    starts_per_object: 4  # distinct candidate poses tried as starting points ...
    distinct_deg: 20.0    # ... at least this far apart in rotation ...
    fits_per_object: 4    # ... of which this many, the best-overlapping first, start coarse fits
    finalists: 2          # objects carried on to the fine steps
    rotation_step_deg: 8.0  # coarse fits: rotation only, the translation matched to the silhouette's moments
    translation_step: 0.05  # fraction of the object's bounding radius, halved per level (fine steps)
    coarse_levels: 3
    fine_levels: 2
    max_evaluations: 150  # silhouette renders per fit and stage
    max_renders: 1500     # silhouette renders of one verified view in all (bench/high_face.py)
    tie_iou: 0.002        # another object's fit must beat the descriptors' choice by more than this
    full_search: true     # a verified view's candidates come from the whole database, 2x views per object
