# maps_tests (unit): synthetic maps and scans with exact answers.
# maps_data_tests (integration): ../shared/datasets/3d/mapping and bunny
# (skipped when absent).
file(GLOB MAPS_UNIT_TESTS CONFIGURE_DEPENDS *_test.cc)
list(FILTER MAPS_UNIT_TESTS EXCLUDE REGEX "_data_test\\.cc$")
file(GLOB MAPS_DATA_TESTS CONFIGURE_DEPENDS *_data_test.cc)
if(MAPS_UNIT_TESTS)
  percept_test(maps_tests unit
    SOURCES ${MAPS_UNIT_TESTS}
    LIBS percept_maps percept_cloud percept_optim percept_core ${OCTOMAP_LIBRARIES}
         nlohmann_json::nlohmann_json)
  target_include_directories(maps_tests SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
endif()
if(MAPS_DATA_TESTS)
  percept_test(maps_data_tests integration
    SOURCES ${MAPS_DATA_TESTS}
    LIBS percept_maps percept_cloud percept_optim percept_core ${OCTOMAP_LIBRARIES}
         nlohmann_json::nlohmann_json)
  target_include_directories(maps_data_tests SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
  add_dependencies(maps_data_tests percept)
endif()
