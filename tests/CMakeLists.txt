include(GoogleTest)

# percept_test(NAME LABEL SOURCES... LIBS ...): a GTest binary whose cases are
# registered with ctest under LABEL (unit or integration).
function(percept_test name label)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/tests)
  target_compile_definitions(${name} PRIVATE
    PERCEPT_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    PERCEPT_SHARED_DATASETS="${CMAKE_SOURCE_DIR}/../shared/datasets"
    PERCEPT_BINARY="$<TARGET_FILE:percept>")
  gtest_discover_tests(${name}
    DISCOVERY_MODE PRE_TEST
    PROPERTIES LABELS ${label}
    WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
endfunction()

add_subdirectory(core)
add_subdirectory(geometry)
add_subdirectory(optim)
add_subdirectory(features)
add_subdirectory(pipeline)
add_subdirectory(sfm)
add_subdirectory(cloud)
add_subdirectory(recognition2d)
add_subdirectory(maps)
add_subdirectory(recognition3d)
add_subdirectory(integration)
add_subdirectory(bench)
