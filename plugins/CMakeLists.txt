# Native stages of the hybrid-map workflow.
#
#   cmake -S plugins -B plugins/build -DCMAKE_BUILD_TYPE=Release
#   cmake --build plugins/build -j2
#   ctest --test-dir plugins/build
#
# Layout (adding a file needs no edit here; the globs use CONFIGURE_DEPENDS so
# a new file is picked up by the next build):
#   include/hybridmap/**.h   public headers, namespace hybridmap
#   src/*.cc                 -> static library hybridmap_core
#   tools/<stage>.cc         -> executable bin/<stage> (one per file)
#   tests/*_test.cc          -> one GoogleTest binary per file, run by ctest
cmake_minimum_required(VERSION 3.18)
project(hybridmap LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# Portable binaries: no -march=native. Release uses CMake's -O3 -DNDEBUG.

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(HYBRIDMAP_BUILD_TESTS "Build the GoogleTest tests" ON)
option(HYBRIDMAP_BUILD_FUZZ "Build the fuzz targets of fuzz/ (their regression corpus runs in ctest)" ON)
option(HYBRIDMAP_LIBFUZZER "Link the fuzz targets with libFuzzer (clang; fuzz/run_fuzz.sh)" OFF)
option(HYBRIDMAP_SANITIZE "Build with -fsanitize=address,undefined (make test-sanitize)" OFF)
set(HYBRIDMAP_TEST_TIMEOUT 300)
if(HYBRIDMAP_SANITIZE)
  set(HYBRIDMAP_TEST_TIMEOUT 1200)  # ASan/UBSan at -O1: RANSAC tests run ~5x slower
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(HYBRIDMAP_LIBFUZZER)
  add_compile_options(-fsanitize=fuzzer-no-link)  # coverage of the readers for libFuzzer
endif()

# ---------------------------------------------------------------- dependencies
find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# Ceres: non-linear pose refinement in the localizer (src/absolute_pose.cc).
find_package(Ceres REQUIRED)

# Serial HDF5 (Debian also ships an OpenMPI build; never pick that one).
set(HDF5_PREFER_PARALLEL OFF)
find_package(HDF5 REQUIRED COMPONENTS C)
if(HDF5_IS_PARALLEL)
  message(WARNING "Found a parallel (MPI) HDF5; the serial one is expected.")
endif()

# FLANN's C++ API is header-only apart from lz4. Its pkg-config file drags in
# -lhdf5 -lmpi, so it is not used: headers plus liblz4, as an interface target
# for the stages that want FLANN (hybridmap::flann).
find_path(FLANN_INCLUDE_DIR flann/flann.hpp REQUIRED)
find_library(LZ4_LIBRARY NAMES lz4 REQUIRED)
add_library(hybridmap_flann INTERFACE)
add_library(hybridmap::flann ALIAS hybridmap_flann)
target_include_directories(hybridmap_flann SYSTEM INTERFACE ${FLANN_INCLUDE_DIR})
target_link_libraries(hybridmap_flann INTERFACE ${LZ4_LIBRARY})

# Warnings for our own targets only.
add_library(hybridmap_warnings INTERFACE)
target_compile_options(hybridmap_warnings INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wno-unused-parameter>)

# ---------------------------------------------------------------- core library
file(GLOB HYBRIDMAP_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
file(GLOB_RECURSE HYBRIDMAP_CORE_HEADERS CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/include/hybridmap/*.h)
add_library(hybridmap_core STATIC ${HYBRIDMAP_CORE_SOURCES} ${HYBRIDMAP_CORE_HEADERS})
target_include_directories(hybridmap_core PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(hybridmap_core SYSTEM PUBLIC ${HDF5_INCLUDE_DIRS})
target_compile_definitions(hybridmap_core PUBLIC ${HDF5_DEFINITIONS})
target_link_libraries(hybridmap_core
  PUBLIC Eigen3::Eigen ${HDF5_C_LIBRARIES} Threads::Threads hybridmap::flann Ceres::ceres
  PRIVATE hybridmap_warnings)

# ---------------------------------------------------------------- tools
file(GLOB HYBRIDMAP_TOOL_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/tools/*.cc)
foreach(tool_source ${HYBRIDMAP_TOOL_SOURCES})
  get_filename_component(tool_name ${tool_source} NAME_WE)
  add_executable(${tool_name} ${tool_source})
  target_link_libraries(${tool_name} PRIVATE hybridmap_core hybridmap_warnings)
endforeach()

# ---------------------------------------------------------------- tests
if(HYBRIDMAP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  file(GLOB HYBRIDMAP_TEST_SOURCES CONFIGURE_DEPENDS
    ${CMAKE_CURRENT_SOURCE_DIR}/tests/*_test.cc)
  foreach(test_source ${HYBRIDMAP_TEST_SOURCES})
    get_filename_component(test_name ${test_source} NAME_WE)
    add_executable(${test_name} ${test_source})
    target_link_libraries(${test_name}
      PRIVATE hybridmap_core GTest::gtest GTest::gtest_main hybridmap_warnings)
    # Tests get a scratch folder; tools are found via HYBRIDMAP_BIN_DIR.
    target_compile_definitions(${test_name} PRIVATE
      HYBRIDMAP_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
    gtest_discover_tests(${test_name}
      WORKING_DIRECTORY ${CMAKE_BINARY_DIR}
      DISCOVERY_TIMEOUT 60
      PROPERTIES TIMEOUT ${HYBRIDMAP_TEST_TIMEOUT})
  endforeach()
endif()

# ---------------------------------------------------------------- fuzzing
if(HYBRIDMAP_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
