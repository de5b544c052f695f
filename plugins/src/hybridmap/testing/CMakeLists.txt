# Header-only helpers of the tests: tiny scenes, file corruption, test maps.
add_library(hybridmap_testing INTERFACE)
add_library(hybridmap::testing ALIAS hybridmap_testing)
target_link_libraries(hybridmap_testing INTERFACE hybridmap::compression hybridmap::scene
                      hybridmap::io)
