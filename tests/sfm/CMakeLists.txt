file(GLOB SFM_TEST_SOURCES CONFIGURE_DEPENDS *_test.cc)
percept_test(sfm_tests unit
  SOURCES ${SFM_TEST_SOURCES}
  LIBS percept_sfm percept_geometry percept_core)
