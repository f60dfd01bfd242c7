# libbz2: reading Bundle-Adjustment-in-the-Large problems (.bz2). Debian: libbz2-dev
find_package(BZip2 QUIET)
percept_require(BZip2 1.0 libbz2-dev "${BZIP2_FOUND}" "${BZIP2_VERSION_STRING}")
