# The default pipeline, on the embedded half-resolution Herz-Jesu-P8 images.
# Run it with scripts/demo, or: build/apps/percept/percept run configs/default.yaml
# Today it runs the SfM front end: images, SIFT features, exhaustive matching
# and two-view verification. The mapper, bundle adjustment, export and the
# evaluation against datasets/herz-jesus-p8/gt join as those stages land.
version: 1
workspace: ../runs/default
threads: 0
seed: 0
stages:
  - import_images:
      path: ../datasets/herz-jesus-p8/images
      camera: {model: PINHOLE, params: [1379.74, 1382.08, 760.345, 503.405], single: true}
  - features:     {type: sift, max_features: 8192}
  - matching:     {pairs: exhaustive, ratio: 0.8, cross_check: false}
  - verification: {min_inliers: 15, max_error_px: 4.0}
