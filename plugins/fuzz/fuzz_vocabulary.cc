// vocabulary.h5 (schemas/vocabulary_h5.md).
#include "fuzz_reader.h"
#include "hybridmap/retrieval/vocabulary_io.h"

HYBRIDMAP_FUZZ_TARGET(hybridmap::ReadVocabulary(path))
