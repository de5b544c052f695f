// Stage `compress`: scene.h5 + descriptors.h5 + words.h5 + vocabulary.h5 ->
// map.h5 (schemas/map_h5.md). The tool plugins/tools/compress.cc only parses
// arguments and calls RunCompress.
#pragma once

#include <string>

#include "hybridmap/compression/compression.h"
#include "hybridmap/compression/map_file.h"
#include "hybridmap/util/progress.h"

namespace hybridmap {

struct CompressInputs {
  std::string scene;        // scene.h5
  std::string descriptors;  // descriptors.h5
  std::string words;        // words.h5
  std::string vocabulary;   // vocabulary.h5
};

// Reads and cross-checks the inputs (point counts, word range), builds the
// map and writes it atomically to `output`. Throws InputError naming the file
// and the problem, std::invalid_argument for bad options.
HybridMap RunCompress(const CompressInputs& inputs, const CompressionOptions& options,
                      const std::string& output, const Progress& progress = {});

}  // namespace hybridmap
