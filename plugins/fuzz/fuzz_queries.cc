// queries.h5 (schemas/queries_h5.md).
#include "fuzz_reader.h"
#include "hybridmap/scene/queries_io.h"

HYBRIDMAP_FUZZ_TARGET(hybridmap::ReadQueries(path))
