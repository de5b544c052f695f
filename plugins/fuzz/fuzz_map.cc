// map.h5 (schemas/map_h5.md).
#include "fuzz_reader.h"
#include "hybridmap/compression/map_file.h"

HYBRIDMAP_FUZZ_TARGET(hybridmap::ReadMap(path))
