# Ceres Solver 2.1: all nonlinear least squares. Debian: libceres-dev
find_package(Ceres 2.1 QUIET)
percept_require(Ceres 2.1 libceres-dev "${Ceres_FOUND}" "${Ceres_VERSION}")
