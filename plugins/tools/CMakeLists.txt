# Stage binaries: bin/<stage>, one thin main() each over hybridmap::stages.
foreach(tool average_descriptors train_vocabulary assign_words compress localize)
  add_executable(${tool} ${tool}.cc)
  target_link_libraries(${tool} PRIVATE hybridmap::stages hybridmap_warnings)
endforeach()
# Runs the binaries (stages and benchmark/generate_synthetic_scene) end to end.
hybridmap_add_test(tools_test LINK hybridmap::stages hybridmap::testing)
