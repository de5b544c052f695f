// descriptors.h5 (schemas/descriptors_h5.md).
#include "fuzz_reader.h"
#include "hybridmap/scene/descriptors_io.h"

HYBRIDMAP_FUZZ_TARGET(hybridmap::ReadDescriptorsFile(path))
