// Reader/writer for scene.h5 (schemas/scene_h5.md, format_version 1).
#pragma once

#include <string>

#include "hybridmap/scene/scene.h"

namespace hybridmap {

constexpr int64_t kSceneFormatVersion = 1;

// Reads and validates a whole scene.h5. With `with_descriptors` false the
// tracks/descriptor dataset is checked (dtype, shape) but not loaded.
// Throws InputError naming the file and the offending dataset.
Scene ReadScene(const std::string& path, bool with_descriptors = true);

// Reads only tracks/offsets and tracks/descriptor (validated), plus the
// scene name. Used by stages that only need descriptors.
SceneTracks ReadSceneDescriptors(const std::string& path, std::string* scene_name = nullptr);

// Validates `scene` and writes it atomically (temp file + rename).
void WriteScene(const std::string& path, const Scene& scene);

}  // namespace hybridmap
