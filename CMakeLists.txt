cmake_minimum_required(VERSION 3.20)
# C is enabled as well as CXX: PCL's config loads VTK's, which needs MPI::MPI_C.
project(percept VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

add_compile_options(-Wall -Wextra)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/third_party_cmake")
include(PerceptRequire)
include(UseEigen)
include(UseSpdlog)
include(UseYamlCpp)
include(UseNlohmannJson)
include(UseCLI11)
include(UseOpenCV)
include(UseCeres)
include(UsePCL)
include(UseOctoMap)
include(UseFLANN)
include(UseExif)
include(UseBZip2)
include(UseAssimp)

option(PERCEPT_BUILD_TESTS "Build the tests" ON)

# percept_module(NAME SOURCES... DEPS ...): static library percept_NAME with
# public headers under modules/NAME/include.
function(percept_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(percept_${name} STATIC ${ARG_SOURCES})
  target_include_directories(percept_${name}
    PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
    PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(percept_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
endfunction()

add_subdirectory(modules/core)
add_subdirectory(modules/geometry)
add_subdirectory(modules/optim)
add_subdirectory(modules/features)
add_subdirectory(modules/pipeline)
add_subdirectory(modules/sfm)
add_subdirectory(modules/cloud)
add_subdirectory(modules/recognition2d)
add_subdirectory(modules/maps)
add_subdirectory(modules/recognition3d)
add_subdirectory(apps/percept)

if(PERCEPT_BUILD_TESTS)
  enable_testing()
  include(UseGTest)
  add_subdirectory(tests)
endif()
