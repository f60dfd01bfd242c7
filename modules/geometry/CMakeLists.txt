# percept_geometry: similarity/rigid alignment, the RANSAC engine, two-view
# geometry, camera evaluation against ground truth. Eigen only.
file(GLOB GEOMETRY_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(geometry
  SOURCES ${GEOMETRY_SOURCES}
  PUBLIC_DEPS percept_core)

file(GLOB GEOMETRY_STAGE_SOURCES CONFIGURE_DEPENDS stages/*.cc)
add_library(percept_geometry_stages STATIC ${GEOMETRY_STAGE_SOURCES})
target_include_directories(percept_geometry_stages PUBLIC stages/include)
target_link_libraries(percept_geometry_stages
  PUBLIC percept_pipeline percept_geometry
  PRIVATE percept_features percept_features_stages percept_core_stages nlohmann_json::nlohmann_json)
