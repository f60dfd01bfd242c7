# optim_tests (unit): synthetic problems with exact answers.
# optim_data_tests (integration): ../shared/datasets (skipped when absent).
# The tests write .bz2 files with libbz2 (third_party_cmake/UseBZip2.cmake).
file(GLOB OPTIM_TEST_SOURCES CONFIGURE_DEPENDS *_test.cc)
list(FILTER OPTIM_TEST_SOURCES EXCLUDE REGEX "_data_test\\.cc$")
file(GLOB OPTIM_DATA_TESTS CONFIGURE_DEPENDS *_data_test.cc)
percept_test(optim_tests unit
  SOURCES ${OPTIM_TEST_SOURCES}
  LIBS percept_optim percept_core BZip2::BZip2 nlohmann_json::nlohmann_json)
add_dependencies(optim_tests percept)
if(OPTIM_DATA_TESTS)
  percept_test(optim_data_tests integration
    SOURCES ${OPTIM_DATA_TESTS}
    LIBS percept_optim percept_geometry percept_core)
endif()
