# Point selection under a byte budget and the map.h5 format.
hybridmap_add_library(compression
  SOURCES compression.cc map_builder.cc map_file.cc
  PUBLIC_LINK hybridmap::scene hybridmap::io hybridmap::util)
hybridmap_add_test(compression_test LINK hybridmap::stages hybridmap::testing)
