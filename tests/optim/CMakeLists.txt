# The tests write .bz2 files with libbz2 (third_party_cmake/UseBZip2.cmake).
file(GLOB OPTIM_TEST_SOURCES CONFIGURE_DEPENDS *_test.cc)
percept_test(optim_tests unit
  SOURCES ${OPTIM_TEST_SOURCES}
  LIBS percept_optim percept_core BZip2::BZip2 nlohmann_json::nlohmann_json)
add_dependencies(optim_tests percept)
