// Stage average_descriptors: scene.h5 (+ vocabulary.h5 in per-word mode) ->
// descriptors.h5 (schemas/descriptors_h5.md). The tool
// plugins/tools/average_descriptors.cc only parses arguments and calls
// RunAverageDescriptors.
#pragma once

#include <cstdint>
#include <string>

#include "hybridmap/retrieval/word_assigner.h"
#include "hybridmap/scene/scene_io.h"
#include "hybridmap/util/progress.h"

namespace hybridmap {

struct AverageDescriptorsOptions {
  // "integer_mean" or "integer_mean_per_word" (config descriptors.mode).
  std::string mode = "integer_mean";
  // Word assignment of observation descriptors in per-word mode (config
  // vocabulary.trees / vocabulary.checks / vocabulary.seed).
  WordAssignerOptions assignment;
  // Worker threads; <= 0 means all hardware threads.
  int threads = 1;
  // Observation descriptors read and averaged at once (CLI
  // --read-chunk-rows): whole points, so a chunk holds more rows only when
  // one point's track is longer. The output does not depend on it; memory
  // does (default kDefaultReadChunkRows, 64 MiB).
  int64_t read_chunk_rows = kDefaultReadChunkRows;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

struct AverageDescriptorsInputs {
  std::string scene;       // scene.h5
  std::string vocabulary;  // vocabulary.h5; per-word mode only (ignored otherwise)
};

// Reads the inputs, averages (scene/descriptors.h), writes descriptors.h5
// atomically to `output`. The scene's observation descriptors are read
// read_chunk_rows at a time (SceneDescriptorReader), so the stage holds one
// chunk and the output, never all observations. Throws on any error, leaving
// no output.
void RunAverageDescriptors(const AverageDescriptorsInputs& inputs, const std::string& output,
                           const AverageDescriptorsOptions& options, const Progress& progress = {});

}  // namespace hybridmap
