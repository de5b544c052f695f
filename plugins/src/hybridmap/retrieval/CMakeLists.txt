# Visual words: k-means vocabulary and tree, seeded kd-forest, quantized word
# search, word assignment (exact / kd-forest, and the tree descent of query
# words), and the vocabulary.h5 / words.h5 formats.
hybridmap_add_library(retrieval
  SOURCES byte_descriptor_scan.cc kd_forest.cc quantized_words.cc word_assigner.cc
          tree_word_assigner.cc vocabulary.cc vocabulary_io.cc words.cc words_io.cc
  PUBLIC_LINK hybridmap::io hybridmap::util)
hybridmap_add_test(byte_descriptor_scan_test LINK hybridmap::retrieval)
hybridmap_add_test(quantized_words_test LINK hybridmap::retrieval)
hybridmap_add_test(word_assigner_test LINK hybridmap::retrieval hybridmap::testing)
hybridmap_add_test(tree_word_assigner_test LINK hybridmap::retrieval hybridmap::testing)
hybridmap_add_test(vocabulary_test LINK hybridmap::stages hybridmap::testing)
