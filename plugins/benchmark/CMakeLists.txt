# Benchmarks, written to bin/benchmark/ apart from the stage binaries, and the
# problem generator they share with the tests (as PoseLib's benchmark/).
add_library(hybridmap_problem_generator INTERFACE)
add_library(hybridmap::problem_generator ALIAS hybridmap_problem_generator)
target_include_directories(hybridmap_problem_generator INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(hybridmap_problem_generator INTERFACE hybridmap::estimators)

foreach(bench bench_solvers bench_ransac bench_descriptors bench_compression
              bench_localization_scale generate_synthetic_scene
              rebuild_vocabulary_tree bench_score_kernels)
  add_executable(${bench} ${bench}.cc)
  target_link_libraries(${bench} PRIVATE hybridmap::stages hybridmap::problem_generator
                        hybridmap_warnings)
  set_target_properties(${bench} PROPERTIES
    RUNTIME_OUTPUT_DIRECTORY ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/benchmark)
endforeach()
