# percept_recognition3d: CAD models in scans. Keypoints (uniform, ISS),
# local descriptors (SHOT and FPFH through PCL, our spin images), descriptor
# matching (FLANN), correspondence grouping, pose estimation (Umeyama in our
# RANSAC, then the cloud module's ICP), hypothesis verification, and a
# synthetic scene generator with exact truth. PCL and FLANN stay in src/: the
# public headers expose Eigen, percept and std types only. PCL's feature
# headers are kept to pcl_descriptors.cc (one ~20 s, ~1 GB unit).
file(GLOB RECOGNITION3D_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(recognition3d
  SOURCES ${RECOGNITION3D_SOURCES}
  PUBLIC_DEPS percept_core percept_geometry percept_cloud
  PRIVATE_DEPS ${PCL_LIBRARIES} FLANN::FLANN nlohmann_json::nlohmann_json)
target_include_directories(percept_recognition3d SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(percept_recognition3d PRIVATE ${PCL_DEFINITIONS})

file(GLOB RECOGNITION3D_STAGE_SOURCES CONFIGURE_DEPENDS stages/*.cc)
if(RECOGNITION3D_STAGE_SOURCES)
  add_library(percept_recognition3d_stages STATIC ${RECOGNITION3D_STAGE_SOURCES})
  target_include_directories(percept_recognition3d_stages PUBLIC stages/include)
  target_link_libraries(percept_recognition3d_stages
    PUBLIC percept_pipeline percept_recognition3d
    PRIVATE percept_core percept_cloud nlohmann_json::nlohmann_json)
endif()
