file(GLOB PIPELINE_TEST_SOURCES CONFIGURE_DEPENDS *_test.cc)
percept_test(pipeline_tests unit
  SOURCES ${PIPELINE_TEST_SOURCES}
  LIBS percept_pipeline percept_core_stages percept_geometry_stages percept_core PkgConfig::EXIF)
