# SfM scene data (points, images, tracks), query features, per-point
# descriptors, the synthetic scene generator, and their HDF5 formats.
hybridmap_add_library(scene
  SOURCES scene.cc scene_io.cc queries_io.cc descriptors.cc descriptors_io.cc
          synthetic_scene.cc
  PUBLIC_LINK hybridmap::io hybridmap::util)
hybridmap_add_test(descriptors_test LINK hybridmap::stages hybridmap::testing)
hybridmap_add_test(scene_io_test LINK hybridmap::scene hybridmap::testing)
hybridmap_add_test(synthetic_scene_test LINK hybridmap::scene hybridmap::testing)
