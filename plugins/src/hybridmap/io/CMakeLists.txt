# File primitives: the HDF5 wrapper, its compact-file helpers (hdf5_small: files
# whose every byte is accounted for) and atomic (write-then-rename) output.
hybridmap_add_library(io
  SOURCES hdf5.cc hdf5_small.cc atomic_file.cc
  PUBLIC_LINK hybridmap::util ${HDF5_C_LIBRARIES})
target_include_directories(hybridmap_io SYSTEM PUBLIC ${HDF5_INCLUDE_DIRS})
target_compile_definitions(hybridmap_io PUBLIC ${HDF5_DEFINITIONS})
hybridmap_add_test(hdf5_test LINK hybridmap::io hybridmap::testing)
