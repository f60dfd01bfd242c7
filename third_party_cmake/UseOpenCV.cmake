# OpenCV 4.6 with contrib: image I/O, SIFT, reference implementations in tests.
# Debian 12 ships no xfeatures2d (no SURF); ask only for modules that exist.
# 'dpm' comes from the contrib package and is checked here so that a missing
# package is reported at configure time. Debian: libopencv-dev libopencv-contrib-dev
find_package(OpenCV 4.6 QUIET
             COMPONENTS core imgproc imgcodecs calib3d features2d flann objdetect dpm)
percept_require(OpenCV 4.6 "libopencv-dev libopencv-contrib-dev" "${OpenCV_FOUND}" "${OpenCV_VERSION}")
