# percept_recognition2d: generalized distance transforms, Felzenszwalb HOG and
# feature pyramids, pictorial structures / deformable part models (inference,
# import of OpenCV and voc-release models), and deformable landmark models.
# OpenCV (image decoding, resizing, XML FileStorage) stays in src/: the public
# headers expose Eigen, percept and std types only.
file(GLOB RECOGNITION2D_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(recognition2d
  SOURCES ${RECOGNITION2D_SOURCES}
  PUBLIC_DEPS percept_core percept_geometry
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs opencv_objdetect nlohmann_json::nlohmann_json)

file(GLOB RECOGNITION2D_STAGE_SOURCES CONFIGURE_DEPENDS stages/*.cc)
if(RECOGNITION2D_STAGE_SOURCES)
  add_library(percept_recognition2d_stages STATIC ${RECOGNITION2D_STAGE_SOURCES})
  target_include_directories(percept_recognition2d_stages PUBLIC stages/include)
  # OpenCV draws the --visualize PNGs.
  target_link_libraries(percept_recognition2d_stages
    PUBLIC percept_pipeline percept_recognition2d
    PRIVATE percept_core percept_core_stages nlohmann_json::nlohmann_json
            opencv_core opencv_imgproc opencv_imgcodecs)
endif()
