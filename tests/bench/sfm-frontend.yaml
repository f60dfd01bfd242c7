# Benchmark pipeline: SfM front end. tests/bench/sfm_frontend_vs_colmap.sh
# sets the image folder and intrinsics with --set.
version: 1
stages:
  - import_images: {path: ., camera: {model: PINHOLE, single: true}}
  - features: {type: rootsift, max_features: 8192}  # COLMAP normalises L1_ROOT too
  - matching: {pairs: exhaustive, ratio: 0.8}
  - verification: {min_inliers: 15, max_error_px: 4.0}
