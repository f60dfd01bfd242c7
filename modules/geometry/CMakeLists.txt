# percept_geometry: similarity/rigid alignment, the RANSAC engine, camera
# evaluation against ground truth. Eigen only.
file(GLOB GEOMETRY_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(geometry
  SOURCES ${GEOMETRY_SOURCES}
  PUBLIC_DEPS percept_core)
