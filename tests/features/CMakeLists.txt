file(GLOB FEATURES_TEST_SOURCES CONFIGURE_DEPENDS *_test.cc)
if(FEATURES_TEST_SOURCES)
  percept_test(features_tests unit
    SOURCES ${FEATURES_TEST_SOURCES}
    LIBS percept_features percept_core opencv_core opencv_imgproc opencv_imgcodecs opencv_features2d)
endif()
