# percept_pipeline: YAML config, stage schemas and registry, validation,
# workspace manifest, cache keys, runner and report.
file(GLOB PIPELINE_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(pipeline
  SOURCES ${PIPELINE_SOURCES}
  PUBLIC_DEPS percept_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS yaml-cpp)
