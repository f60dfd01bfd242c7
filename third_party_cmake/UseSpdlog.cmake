# spdlog 1.10: logging. Debian: libspdlog-dev
find_package(spdlog 1.10 QUIET)
percept_require(spdlog 1.10 libspdlog-dev "${spdlog_FOUND}" "${spdlog_VERSION}")
