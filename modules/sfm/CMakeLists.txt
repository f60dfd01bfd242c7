# percept_sfm: tracks and the incremental mapper (geometry for the solvers,
# optim for bundle adjustment); OpenCV (image reading for point colours)
# stays in src/.
file(GLOB SFM_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(sfm
  SOURCES ${SFM_SOURCES}
  PUBLIC_DEPS percept_core percept_geometry percept_optim
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs)

file(GLOB SFM_STAGE_SOURCES CONFIGURE_DEPENDS stages/*.cc)
add_library(percept_sfm_stages STATIC ${SFM_STAGE_SOURCES})
target_include_directories(percept_sfm_stages PUBLIC stages/include)
target_link_libraries(percept_sfm_stages
  PUBLIC percept_pipeline
  PRIVATE percept_sfm percept_features percept_features_stages percept_geometry_stages
          percept_core_stages percept_core nlohmann_json::nlohmann_json)
