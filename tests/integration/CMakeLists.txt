file(GLOB INTEGRATION_TEST_SOURCES CONFIGURE_DEPENDS *_test.cc)
percept_test(integration_tests integration
  SOURCES ${INTEGRATION_TEST_SOURCES}
  LIBS percept_geometry_stages percept_geometry percept_recognition2d percept_maps percept_cloud percept_core
       nlohmann_json::nlohmann_json opencv_core opencv_imgcodecs opencv_imgproc)
add_dependencies(integration_tests percept)
