# percept_optim: nonlinear least squares with Ceres: bundle adjustment over a
# Reconstruction, and Bundle-Adjustment-in-the-Large (BAL) problems. Ceres and
# libbz2 are private: the public headers expose Eigen, percept and std types.
file(GLOB OPTIM_SOURCES CONFIGURE_DEPENDS src/*.cc)
percept_module(optim
  SOURCES ${OPTIM_SOURCES}
  PUBLIC_DEPS percept_core
  PRIVATE_DEPS Ceres::ceres BZip2::BZip2)

file(GLOB OPTIM_STAGE_SOURCES CONFIGURE_DEPENDS stages/*.cc)
add_library(percept_optim_stages STATIC ${OPTIM_STAGE_SOURCES})
target_include_directories(percept_optim_stages PUBLIC stages/include)
target_link_libraries(percept_optim_stages
  PUBLIC percept_pipeline percept_optim
  PRIVATE nlohmann_json::nlohmann_json)
