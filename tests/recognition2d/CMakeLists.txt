# recognition2d_tests (unit): synthetic data with exact answers (brute force
# and OpenCV as oracles). recognition2d_data_tests (integration): the models and
# images of ../shared/datasets/2d (skipped when absent), with OpenCV's
# cv::dpm::DPMDetector as the reference.
file(GLOB R2D_UNIT_TESTS CONFIGURE_DEPENDS *_test.cc)
list(FILTER R2D_UNIT_TESTS EXCLUDE REGEX "_data_test\\.cc$")
file(GLOB R2D_DATA_TESTS CONFIGURE_DEPENDS *_data_test.cc)
percept_test(recognition2d_tests unit
  SOURCES ${R2D_UNIT_TESTS}
  LIBS percept_recognition2d percept_core opencv_core opencv_imgproc opencv_imgcodecs)
# ncc_search_test.cc tests a private unit of the module directly.
target_include_directories(recognition2d_tests PRIVATE ${CMAKE_SOURCE_DIR}/modules/recognition2d/src)
if(R2D_DATA_TESTS)
  percept_test(recognition2d_data_tests integration
    SOURCES ${R2D_DATA_TESTS}
    LIBS percept_recognition2d percept_core opencv_core opencv_imgproc opencv_imgcodecs opencv_dpm
         nlohmann_json::nlohmann_json)
endif()
