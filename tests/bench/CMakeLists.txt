# Helper programs of the benchmark scripts in this folder. EXCLUDE_FROM_ALL:
# each script builds the target it needs (cmake --build build --target ...).

# icp_vs_open3d_pcl.sh: percept and PCL point-to-plane ICP on the bunny pairs.
add_executable(icp_bench EXCLUDE_FROM_ALL icp_bench.cc)
target_link_libraries(icp_bench PRIVATE percept_cloud percept_core ${PCL_LIBRARIES})
target_include_directories(icp_bench SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_include_directories(icp_bench PRIVATE ${CMAKE_SOURCE_DIR}/tests)
target_compile_definitions(icp_bench PRIVATE ${PCL_DEFINITIONS})

# global_vs_open3d.sh: percept's GlobalRegistration (FPFH + RANSAC) on the
# 3DMatch redkitchen pair from seeded random poses.
add_executable(global_registration_bench EXCLUDE_FROM_ALL global_registration_bench.cc)
target_link_libraries(global_registration_bench PRIVATE percept_cloud percept_core)

# parts2d.sh: percept_recognition2d's distance transforms and part-model
# detector against cv::distanceTransform and cv::dpm::DPMDetector.
add_executable(parts2d_bench EXCLUDE_FROM_ALL parts2d_bench.cc)
target_link_libraries(parts2d_bench PRIVATE percept_recognition2d percept_core
  opencv_core opencv_imgproc opencv_imgcodecs opencv_dpm)

# landmarks.sh: percept's landmark locator (ccsm, psm, asm) against dlib's
# 68-point shape predictor, and the evaluation + CED plot of both. dlib
# (Debian libdlib-dev) is a benchmark-only dependency: without it the target
# is absent and the script says so.
find_package(dlib CONFIG QUIET)
if(dlib_FOUND)
  add_executable(landmarks_bench EXCLUDE_FROM_ALL landmarks_bench.cc)
  target_link_libraries(landmarks_bench PRIVATE percept_recognition2d percept_core
    opencv_core opencv_imgproc opencv_imgcodecs dlib::dlib)
endif()

# maps.sh: percept's occupancy insertion against OctoMap's graph2tree on a
# simulated scan graph of geb079, and scan_graph's time per scan pair.
add_executable(maps_bench EXCLUDE_FROM_ALL maps_bench.cc)
target_link_libraries(maps_bench PRIVATE percept_maps percept_core)

# recognition3d.sh: PCL's reference for percept_recognition3d, the recipe of
# PCL's correspondence-grouping tutorial (SHOT + geometric consistency).
add_executable(recognition3d_pcl_bench EXCLUDE_FROM_ALL recognition3d_pcl_bench.cc)
target_link_libraries(recognition3d_pcl_bench PRIVATE ${PCL_LIBRARIES} nlohmann_json::nlohmann_json)
target_include_directories(recognition3d_pcl_bench SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(recognition3d_pcl_bench PRIVATE ${PCL_DEFINITIONS})

# recognition3d.sh: the synthetic scenes of recognition3d_data_tests written
# to files, for percept and PCL's recipe alike.
add_executable(recognition3d_synthetic_bench EXCLUDE_FROM_ALL recognition3d_synthetic_bench.cc)
target_link_libraries(recognition3d_synthetic_bench PRIVATE percept_recognition3d percept_cloud
  percept_core nlohmann_json::nlohmann_json)
