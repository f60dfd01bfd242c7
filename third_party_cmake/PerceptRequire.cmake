# percept_require(NAME VERSION DEBIAN_PACKAGE FOUND VERSION_FOUND)
# Fails configuration with the Debian package to install when a dependency is
# missing or older than VERSION.
function(percept_require name min_version debian_package found version_found)
  if(NOT ${found})
    message(FATAL_ERROR
      "percept: ${name} >= ${min_version} not found.\n"
      "  Install it with: sudo apt-get install ${debian_package}\n"
      "  (or run scripts/bootstrap, which installs every dependency)")
  endif()
  if(NOT "${version_found}" STREQUAL "" AND "${version_found}" VERSION_LESS "${min_version}")
    message(FATAL_ERROR
      "percept: ${name} ${version_found} is older than the required ${min_version}.\n"
      "  Install the Debian 12 package: sudo apt-get install ${debian_package}")
  endif()
  message(STATUS "percept: ${name} ${version_found}")
endfunction()
