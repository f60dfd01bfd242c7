# nlohmann-json 3.11: manifest.json, report.json, artifacts. Debian: nlohmann-json3-dev
find_package(nlohmann_json 3.11 QUIET)
percept_require(nlohmann-json 3.11 nlohmann-json3-dev "${nlohmann_json_FOUND}" "${nlohmann_json_VERSION}")
