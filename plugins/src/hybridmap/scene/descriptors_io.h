// Reader/writer for descriptors.h5 (schemas/descriptors_h5.md, format_version 1).
#pragma once

#include <string>

#include "hybridmap/scene/descriptors.h"

namespace hybridmap {

constexpr int64_t kDescriptorsFormatVersion = 1;

struct DescriptorsFile {
  std::string scene;          // scene name from scene.h5
  std::string vocabulary_id;  // per-word mode: id of the vocabulary used, else ""
  int64_t num_words = 0;      // per-word mode: its size, else 0
  PointDescriptors descriptors;
};

// Validates and writes atomically (temp file + rename).
void WriteDescriptorsFile(const std::string& path, const DescriptorsFile& file);
// Reads and validates; throws InputError naming the file and dataset.
DescriptorsFile ReadDescriptorsFile(const std::string& path);

}  // namespace hybridmap
