# percept_cloud: point-cloud I/O (PLY, PCD, XYZ; meshes through Assimp),
# filters, normals and curvatures, a 3D k-d tree, ICP (ours) and global
# registration / GICP (PCL). PCL and Assimp stay in src/: the public headers
# expose Eigen, percept and std types only. PCL is kept to the few
# translation units named pcl_*.cc (each costs ~20 s and ~1 GB to compile).
file(GLOB CLOUD_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(cloud
  SOURCES ${CLOUD_SOURCES}
  PUBLIC_DEPS percept_core percept_geometry
  PRIVATE_DEPS ${PCL_LIBRARIES} assimp::assimp)
target_include_directories(percept_cloud SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(percept_cloud PRIVATE ${PCL_DEFINITIONS})

file(GLOB CLOUD_STAGE_SOURCES CONFIGURE_DEPENDS stages/*.cc)
add_library(percept_cloud_stages STATIC ${CLOUD_STAGE_SOURCES})
target_include_directories(percept_cloud_stages PUBLIC stages/include)
# OpenCV draws compare's histogram.png.
target_link_libraries(percept_cloud_stages
  PUBLIC percept_pipeline percept_cloud
  PRIVATE percept_core nlohmann_json::nlohmann_json opencv_core opencv_imgproc opencv_imgcodecs)
