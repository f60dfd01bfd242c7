# OctoMap 1.9: occupancy maps (.bt/.ot). Debian: liboctomap-dev
find_package(octomap 1.9 QUIET)
percept_require(OctoMap 1.9 liboctomap-dev "${octomap_FOUND}" "${octomap_VERSION}")
