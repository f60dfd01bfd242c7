# GoogleTest 1.12: unit and integration tests. Debian: libgtest-dev libgmock-dev
find_package(GTest 1.12 QUIET)
percept_require(GoogleTest 1.12 "libgtest-dev libgmock-dev" "${GTest_FOUND}" "${GTest_VERSION}")
