# Fuzz targets of the native readers (included by ../CMakeLists.txt when
# HYBRIDMAP_BUILD_FUZZ is on): one executable fuzz_<layout> per reader.
#   HYBRIDMAP_LIBFUZZER=ON (clang): linked with libFuzzer, for run_fuzz.sh;
#   otherwise a main() that runs the given files once (standalone_main.cc).
# ctest runs every target over its committed regression corpus
# (corpus/<layout>/, made by make_corpus.sh).
set(HYBRIDMAP_FUZZ_LAYOUTS scene queries descriptors vocabulary words map)
foreach(layout ${HYBRIDMAP_FUZZ_LAYOUTS})
  set(target fuzz_${layout})
  if(HYBRIDMAP_LIBFUZZER)
    add_executable(${target} ${target}.cc)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${target} ${target}.cc standalone_main.cc)
  endif()
  target_link_libraries(${target} PRIVATE hybridmap::stages hybridmap_warnings)
  if(HYBRIDMAP_BUILD_TESTS)
    file(GLOB corpus CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${layout}/*)
    if(corpus)
      add_test(NAME ${target}_corpus COMMAND ${target} ${corpus})
      set_tests_properties(${target}_corpus PROPERTIES TIMEOUT ${HYBRIDMAP_TEST_TIMEOUT})
    endif()
  endif()
endforeach()
