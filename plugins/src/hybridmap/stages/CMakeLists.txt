# One unit per binary: <Stage>Inputs, <Stage>Options, Run<Stage>(). The only
# layer that reads inputs and writes outputs.
hybridmap_add_library(stages
  SOURCES average_descriptors.cc train_vocabulary.cc assign_words.cc compress.cc
          localize.cc localize_query.cc localize_vocabulary.cc
  PUBLIC_LINK hybridmap::localization hybridmap::compression hybridmap::scene
              hybridmap::retrieval)
hybridmap_add_test(pipeline_io_test LINK hybridmap::stages hybridmap::testing)
hybridmap_add_test(average_descriptors_test LINK hybridmap::stages hybridmap::testing)
hybridmap_add_test(train_vocabulary_test LINK hybridmap::stages hybridmap::testing)
