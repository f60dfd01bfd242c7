# Eigen 3.4 (header only): linear algebra everywhere. Debian: libeigen3-dev
find_package(Eigen3 3.4 QUIET NO_MODULE)
percept_require(Eigen 3.4 libeigen3-dev "${Eigen3_FOUND}" "${Eigen3_VERSION}")
