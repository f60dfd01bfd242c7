add_executable(percept main.cc reconstruct.cc cloud_commands.cc command_util.cc recognition_commands.cc)
target_link_libraries(percept PRIVATE
  percept_recognition2d_stages percept_cloud_stages percept_cloud percept_sfm_stages percept_optim_stages percept_geometry_stages percept_features_stages percept_core_stages percept_pipeline percept_recognition2d percept_core CLI11::CLI11 yaml-cpp spdlog::spdlog)
target_compile_definitions(percept PRIVATE PERCEPT_VERSION="${PROJECT_VERSION}")
