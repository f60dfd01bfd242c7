# cloud_tests (unit): synthetic data with exact answers, and the embedded data.
# cloud_data_tests (integration): ../shared/datasets/3d (skipped when absent).
# Only files named pcl_oracle_*_test.cc include PCL (as a test oracle).
file(GLOB CLOUD_UNIT_TESTS CONFIGURE_DEPENDS *_test.cc)
list(FILTER CLOUD_UNIT_TESTS EXCLUDE REGEX "_data_test\\.cc$")
file(GLOB CLOUD_DATA_TESTS CONFIGURE_DEPENDS *_data_test.cc)
percept_test(cloud_tests unit
  SOURCES ${CLOUD_UNIT_TESTS}
  LIBS percept_cloud percept_core ${PCL_LIBRARIES})
target_include_directories(cloud_tests SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
if(CLOUD_DATA_TESTS)
  percept_test(cloud_data_tests integration
    SOURCES ${CLOUD_DATA_TESTS}
    LIBS percept_cloud percept_core nlohmann_json::nlohmann_json)
  add_dependencies(cloud_data_tests percept)
endif()
