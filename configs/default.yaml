# The default pipeline, on the embedded half-resolution Herz-Jesu-P8 images
# (datasets/herz-jesus-p8, ground truth with K halved). Run it with
# scripts/demo, or: build/apps/percept/percept run configs/default.yaml
# Structure from motion end to end: SIFT features, exhaustive matching,
# two-view verification, the incremental mapper, a final bundle adjustment,
# export (WORKSPACE/sparse/0, WORKSPACE/points.ply) and the camera errors
# against the ground truth (WORKSPACE/evaluate/evaluation.json).
version: 1
workspace: ../runs/default
threads: 0
seed: 0
stages:
  - import_images:
      path: ../datasets/herz-jesus-p8/images
      camera: {model: PINHOLE, params: [1379.74, 1382.08, 760.345, 503.405], single: true}
  # RootSIFT, as COLMAP normalises its SIFT descriptors (L1_ROOT).
  - features:     {type: rootsift, max_features: 8192}
  - matching:     {pairs: exhaustive, ratio: 0.8, cross_check: false}
  - verification: {min_inliers: 15, max_error_px: 4.0}
  - sfm:          {init_min_tri_angle_deg: 16}
  # The intrinsics are known (given above): keep them fixed.
  - bundle_adjustment: {refine_focal_length: false, refine_extra_params: false}
  - export:       {formats: [colmap_text, colmap_bin, ply]}
  - evaluate:     {ground_truth: ../datasets/herz-jesus-p8/gt, format: strecha}
