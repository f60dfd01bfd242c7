# yaml-cpp 0.7: the pipeline config. Debian: libyaml-cpp-dev
find_package(yaml-cpp 0.7 QUIET)
percept_require(yaml-cpp 0.7 libyaml-cpp-dev "${yaml-cpp_FOUND}" "${yaml-cpp_VERSION}")
