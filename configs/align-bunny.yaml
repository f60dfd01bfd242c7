# Align two Stanford bunny range scans taken about 45 degrees apart, with no
# initial guess: global registration (FPFH + RANSAC), then point-to-plane ICP.
# The result is register/transform.txt (p_bun000 = T p_bun045) and
# register/aligned.ply. Uses the shared datasets next to the repository.
version: 1
workspace: ../runs/align-bunny
stages:
  - load_cloud: {id: scan, path: ../../shared/datasets/3d/bunny/bun045.ply}
  - load_cloud: {id: reference, path: ../../shared/datasets/3d/bunny/bun000.ply}
  - normals: {id: reference_normals, input: reference, k: 20}
  - register:
      source: scan
      target: reference_normals
      init: global
      method: point_to_plane
      max_distance: 0.002
