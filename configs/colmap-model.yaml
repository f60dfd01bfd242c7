# Import a model written by COLMAP 3.8, export it (COLMAP text + binary, PLY)
# and evaluate its cameras against the Strecha ground truth.
# Uses the shared datasets next to the repository.
version: 1
workspace: ../runs/colmap-model
stages:
  - import_model:
      path: ../../shared/datasets/sfm/colmap-models/herz-jesus-p8/bin
  - export: {formats: [colmap_text, colmap_bin, ply]}
  - evaluate:
      ground_truth: ../../shared/datasets/sfm/herz-jesus-p8/gt_dense_cameras
      format: strecha
