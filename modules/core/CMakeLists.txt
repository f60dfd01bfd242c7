# percept_core: data model, COLMAP I/O, status, logging, progress, files.
# Depends on Eigen, spdlog and the standard library only.
file(GLOB CORE_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(core
  SOURCES ${CORE_SOURCES}
  PUBLIC_DEPS Eigen3::Eigen spdlog::spdlog)

file(GLOB CORE_STAGE_SOURCES CONFIGURE_DEPENDS stages/*.cc)
add_library(percept_core_stages STATIC ${CORE_STAGE_SOURCES})
target_include_directories(percept_core_stages PUBLIC stages/include)
target_link_libraries(percept_core_stages
  PUBLIC percept_pipeline percept_core
  PRIVATE percept_geometry nlohmann_json::nlohmann_json PkgConfig::EXIF)
