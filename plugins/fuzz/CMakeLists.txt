# Fuzz targets of the native readers (included by ../CMakeLists.txt when
# HYBRIDMAP_BUILD_FUZZ is on): one executable fuzz_<layout> per reader.
#   HYBRIDMAP_LIBFUZZER=ON (clang): linked with libFuzzer, for run_fuzz.sh;
#   otherwise a main() that runs the given files once (standalone_main.cc).
# ctest runs every target over its regression corpus, which make_corpus.sh
# generates into the build tree first (fixture fuzz_corpus; no binary test
# data in the repository). `-runs=0`: libFuzzer runs the corpus once and
# stops; the standalone main ignores the flag.
set(HYBRIDMAP_FUZZ_LAYOUTS scene queries descriptors vocabulary words map)
set(HYBRIDMAP_CORPUS_PYTHON "${CMAKE_CURRENT_SOURCE_DIR}/../../.venv/bin/python" CACHE FILEPATH
    "Python with h5py that make_corpus.sh writes queries.h5 with")
set(corpus_dir ${CMAKE_BINARY_DIR}/fuzz-corpus)
if(HYBRIDMAP_BUILD_TESTS)
  add_test(NAME fuzz_corpus_generate
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/make_corpus.sh ${corpus_dir}
            ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} ${HYBRIDMAP_CORPUS_PYTHON})
  set_tests_properties(fuzz_corpus_generate PROPERTIES
    FIXTURES_SETUP fuzz_corpus TIMEOUT ${HYBRIDMAP_TEST_TIMEOUT})
endif()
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
    add_test(NAME ${target}_corpus COMMAND ${target} -runs=0 ${corpus_dir}/${layout})
    set_tests_properties(${target}_corpus PROPERTIES
      FIXTURES_REQUIRED fuzz_corpus TIMEOUT ${HYBRIDMAP_TEST_TIMEOUT})
  endif()
endforeach()
