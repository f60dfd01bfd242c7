# Assimp 5.2: mesh import (PLY, OBJ, STL, OFF) for sampling CAD models into
# point clouds. Used only in modules/cloud/src. Debian: libassimp-dev
find_package(assimp 5.2 QUIET CONFIG)
percept_require(Assimp 5.2 libassimp-dev "${assimp_FOUND}" "${assimp_VERSION}")
