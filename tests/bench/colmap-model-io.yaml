# Benchmark pipeline: read a COLMAP binary model and write it as text.
# tests/bench/colmap_model_io sets the paths.
version: 1
stages:
  - import_model: {path: .}
  - export: {formats: [colmap_text]}
