# Native stages of the hybrid-map workflow.
#
#   cmake -S plugins -B plugins/build -DCMAKE_BUILD_TYPE=Release
#   cmake --build plugins/build -j2
#   ctest --test-dir plugins/build
#
# Layout (plugins/README.md has the module map and layering):
#   src/hybridmap/<module>/   foo.h, foo.cc, foo_test.cc side by side; the
#                             module's CMakeLists.txt declares its library
#                             hybridmap_<module> (alias hybridmap::<module>),
#                             whose link dependencies state the layering, and
#                             its tests. Include root: src/ ("hybridmap/io/hdf5.h").
#   tools/<stage>.cc          -> bin/<stage>, thin main()s over hybridmap::stages
#   benchmark/                -> bin/benchmark/bench_*, and the problem generator
#                                shared by the benchmarks and the tests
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
option(HYBRIDMAP_BUILD_PYTHON "Build the Python bindings (python/, nanobind; `make build` turns it on)" OFF)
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

# Serial HDF5 (Debian also ships an OpenMPI build; never pick that one).
set(HDF5_PREFER_PARALLEL OFF)
find_package(HDF5 REQUIRED COMPONENTS C)
if(HDF5_IS_PARALLEL)
  message(WARNING "Found a parallel (MPI) HDF5; the serial one is expected.")
endif()

# Warnings for our own targets only.
add_library(hybridmap_warnings INTERFACE)
target_compile_options(hybridmap_warnings INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wno-unused-parameter>)

# ---------------------------------------------------------------- helpers
# hybridmap_add_library(<module> SOURCES ... [PUBLIC_LINK ...] [PRIVATE_LINK ...])
# -> static library hybridmap_<module>, alias hybridmap::<module>.
function(hybridmap_add_library module)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_LINK;PRIVATE_LINK" ${ARGN})
  add_library(hybridmap_${module} STATIC ${ARG_SOURCES})
  add_library(hybridmap::${module} ALIAS hybridmap_${module})
  target_include_directories(hybridmap_${module} PUBLIC ${HYBRIDMAP_SOURCE_ROOT})
  target_link_libraries(hybridmap_${module}
    PUBLIC ${ARG_PUBLIC_LINK}
    PRIVATE ${ARG_PRIVATE_LINK} hybridmap_warnings)
endfunction()

# hybridmap_add_test(<name> LINK ...): GoogleTest binary <name> from <name>.cc
# in the calling folder, run by ctest. Tests find the stage binaries through
# HYBRIDMAP_BIN_DIR (benchmark binaries under benchmark/ there).
function(hybridmap_add_test name)
  if(NOT HYBRIDMAP_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "" "LINK" ${ARGN})
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name}
    PRIVATE ${ARG_LINK} GTest::gtest GTest::gtest_main hybridmap_warnings)
  target_compile_definitions(${name} PRIVATE
    HYBRIDMAP_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  gtest_discover_tests(${name}
    WORKING_DIRECTORY ${CMAKE_BINARY_DIR}
    DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT ${HYBRIDMAP_TEST_TIMEOUT})
endfunction()

if(HYBRIDMAP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

# ---------------------------------------------------------------- targets
set(HYBRIDMAP_SOURCE_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/src)
add_subdirectory(src/hybridmap)
add_subdirectory(tools)
add_subdirectory(benchmark)

# ---------------------------------------------------------------- Python bindings
if(HYBRIDMAP_BUILD_PYTHON)
  add_subdirectory(python)
endif()

# ---------------------------------------------------------------- fuzzing
if(HYBRIDMAP_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
