// scene.h5 (schemas/scene_h5.md), with and without the descriptors.
#include "fuzz_reader.h"
#include "hybridmap/scene/scene_io.h"

HYBRIDMAP_FUZZ_TARGET((hybridmap::ReadScene(path), hybridmap::ReadSceneDescriptors(path)))
