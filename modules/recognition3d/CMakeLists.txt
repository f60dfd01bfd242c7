# percept_recognition3d: CAD models in scans. Keypoints (uniform, ISS, LSP
# ours; Harris 3D through PCL), local descriptors (our SHOT, src/shot.cc;
# FPFH through PCL, our spin images), descriptor matching (FLANN), correspondence grouping
# (geometric consistency, Hough voting), pose estimation (Umeyama in our
# RANSAC, then the cloud module's ICP), hypothesis verification, the global
# strategy (our rendered views; VFH through PCL, our ESF), and a synthetic
# scene generator with exact truth. PCL and FLANN stay in src/: the public
# headers expose Eigen, percept and std types only. Each PCL family has one
# unit: pcl_descriptors.cc (PCL's SHOT for comparison, FPFH; ~20 s, ~1 GB), pcl_global_descriptors.cc
# (VFH), pcl_keypoints.cc (Harris 3D).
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
