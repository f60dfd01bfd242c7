# percept_maps: 3D mapping from scan sequences. Scan graphs (scans with poses,
# OctoMap's .graph files), graph SLAM from ICP constraints with loop closure
# (pose-graph optimisation is percept_optim's), OctoMap occupancy maps,
# elevation maps and multi-level surface (MLS) maps, and a scan simulator that
# casts rays through an OcTree. OctoMap and OpenCV (PNG top views) stay in src/:
# the public headers expose Eigen, percept and std types only.
file(GLOB MAPS_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(maps
  SOURCES ${MAPS_SOURCES}
  PUBLIC_DEPS percept_core percept_cloud percept_optim
  PRIVATE_DEPS ${OCTOMAP_LIBRARIES} opencv_core opencv_imgproc opencv_imgcodecs
               nlohmann_json::nlohmann_json)
target_include_directories(percept_maps SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})

file(GLOB MAPS_STAGE_SOURCES CONFIGURE_DEPENDS stages/*.cc)
if(MAPS_STAGE_SOURCES)
  add_library(percept_maps_stages STATIC ${MAPS_STAGE_SOURCES})
  target_include_directories(percept_maps_stages PUBLIC stages/include)
  target_link_libraries(percept_maps_stages
    PUBLIC percept_pipeline percept_maps
    PRIVATE percept_core percept_cloud nlohmann_json::nlohmann_json)
endif()
