# Python bindings of the native core (nanobind): module hybridmap._native in
# ${CMAKE_BINARY_DIR}/python/hybridmap/, with its type stub _native.pyi. The
# package python/hybridmap/ adds that folder to its __path__, so nothing is
# built into the source tree. Enabled by HYBRIDMAP_BUILD_PYTHON (`make build`
# turns it on with the virtual environment's interpreter).
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT
  RESULT_VARIABLE nanobind_FOUND_RESULT)
if(NOT nanobind_FOUND_RESULT EQUAL 0)
  message(FATAL_ERROR "HYBRIDMAP_BUILD_PYTHON: nanobind is not installed for ${Python_EXECUTABLE} "
                      "(pip install -r workflow/envs/requirements.txt)")
endif()
find_package(nanobind CONFIG REQUIRED)

set(HYBRIDMAP_PYTHON_DIR ${CMAKE_BINARY_DIR}/python/hybridmap)
nanobind_add_module(hybridmap_native NB_STATIC hybridmap_native.cc)
set_target_properties(hybridmap_native PROPERTIES
  OUTPUT_NAME _native
  LIBRARY_OUTPUT_DIRECTORY ${HYBRIDMAP_PYTHON_DIR})
target_link_libraries(hybridmap_native PRIVATE hybridmap::stages hybridmap_warnings)

nanobind_add_stub(hybridmap_native_stub
  MODULE _native
  OUTPUT ${HYBRIDMAP_PYTHON_DIR}/_native.pyi
  PYTHON_PATH ${HYBRIDMAP_PYTHON_DIR}
  DEPENDS hybridmap_native)
