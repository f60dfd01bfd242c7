# FLANN 1.9: nearest-neighbour search under PCL (through PCL's own FLANN::FLANN
# target). Checked here only, under a prefix of our own: pkg-config variables
# named FLANN_* would be cached and taken up by PCL's FindFLANN, which then
# links -lhdf5 without its library path. Debian: libflann-dev
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(PERCEPT_FLANN QUIET flann)
endif()
percept_require(FLANN 1.9 libflann-dev "${PERCEPT_FLANN_FOUND}" "${PERCEPT_FLANN_VERSION}")
