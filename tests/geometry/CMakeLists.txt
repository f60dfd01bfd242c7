file(GLOB GEOMETRY_TEST_SOURCES CONFIGURE_DEPENDS *_test.cc)
percept_test(geometry_tests unit
  SOURCES ${GEOMETRY_TEST_SOURCES}
  LIBS percept_geometry percept_core opencv_core opencv_calib3d)
