# CLI11 2.1: the command line. Debian: libcli11-dev
find_package(CLI11 2.1 QUIET CONFIG)
percept_require(CLI11 2.1 libcli11-dev "${CLI11_FOUND}" "${CLI11_VERSION}")
