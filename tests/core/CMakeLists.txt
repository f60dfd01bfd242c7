file(GLOB CORE_TEST_SOURCES CONFIGURE_DEPENDS *_test.cc)
percept_test(core_tests unit
  SOURCES ${CORE_TEST_SOURCES}
  LIBS percept_core opencv_core opencv_calib3d opencv_imgcodecs)
