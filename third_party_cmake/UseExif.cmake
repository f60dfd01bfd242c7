# libexif 0.6: EXIF focal lengths for camera priors. Debian: libexif-dev
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(EXIF QUIET IMPORTED_TARGET libexif)
endif()
percept_require(libexif 0.6 libexif-dev "${EXIF_FOUND}" "${EXIF_VERSION}")
