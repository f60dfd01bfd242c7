# percept_features: feature extraction (SIFT, RootSIFT, ORB, AKAZE through
# OpenCV) and descriptor matching (FLANN / Hamming). OpenCV stays in src/.
file(GLOB FEATURES_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(features
  SOURCES ${FEATURES_SOURCES}
  PUBLIC_DEPS percept_core
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs opencv_features2d opencv_flann)

file(GLOB FEATURES_STAGE_SOURCES CONFIGURE_DEPENDS stages/*.cc)
add_library(percept_features_stages STATIC ${FEATURES_STAGE_SOURCES})
target_include_directories(percept_features_stages PUBLIC stages/include)
target_link_libraries(percept_features_stages
  PUBLIC percept_pipeline
  PRIVATE percept_features percept_core_stages percept_core nlohmann_json::nlohmann_json)
