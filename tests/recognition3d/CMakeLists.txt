# recognition3d_tests (unit): synthetic clouds and scenes with exact truth.
# recognition3d_data_tests (integration): ../shared/datasets/3d/recognition
# and bunny (skipped when absent).
file(GLOB RECOGNITION3D_UNIT_TESTS CONFIGURE_DEPENDS *_test.cc)
list(FILTER RECOGNITION3D_UNIT_TESTS EXCLUDE REGEX "_data_test\\.cc$")
file(GLOB RECOGNITION3D_DATA_TESTS CONFIGURE_DEPENDS *_data_test.cc)
if(RECOGNITION3D_UNIT_TESTS)
  percept_test(recognition3d_tests unit
    SOURCES ${RECOGNITION3D_UNIT_TESTS}
    LIBS percept_recognition3d percept_cloud percept_geometry percept_core)
endif()
if(RECOGNITION3D_DATA_TESTS)
  percept_test(recognition3d_data_tests integration
    SOURCES ${RECOGNITION3D_DATA_TESTS}
    LIBS percept_recognition3d percept_cloud percept_geometry percept_core
         nlohmann_json::nlohmann_json)
endif()
