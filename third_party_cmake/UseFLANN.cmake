# FLANN 1.9: descriptor matching. Debian: libflann-dev
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(FLANN QUIET IMPORTED_TARGET flann)
endif()
percept_require(FLANN 1.9 libflann-dev "${FLANN_FOUND}" "${FLANN_VERSION}")
