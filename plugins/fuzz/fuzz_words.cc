// words.h5 (schemas/words_h5.md).
#include "fuzz_reader.h"
#include "hybridmap/retrieval/words_io.h"

HYBRIDMAP_FUZZ_TARGET(hybridmap::ReadWords(path))
