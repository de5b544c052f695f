// compress: scene.h5 + descriptors.h5 + words.h5 + vocabulary.h5 -> map.h5.
// Thin entry: parses arguments and calls RunCompress (stages/compress.h).
#include "hybridmap/stages/compress.h"

#include <string>

#include "hybridmap/util/cli.h"
#include "hybridmap/util/progress.h"

namespace hybridmap {
namespace {

void Run(int argc, const char* const* argv) {
  CompressInputs inputs;
  std::string output;
  CompressionOptions options;
  std::string method = CompressionMethodName(options.method);
  ArgParser args("compress",
                 "Compress a scene into a localization map (map.h5, "
                 "schemas/map_h5.md) under a byte budget.");
  args.Add("scene", &inputs.scene, "scene.h5", /*required=*/true);
  args.Add("descriptors", &inputs.descriptors, "descriptors.h5", true);
  args.Add("words", &inputs.words, "words.h5", true);
  args.Add("vocabulary", &inputs.vocabulary, "vocabulary.h5", true);
  args.Add("output", &output, "map.h5 to write (atomically)", true);
  args.AddConfig("compression.method", &method, "hybrid | kcover | kcd | random | none");
  std::string budget_text = options.BudgetText();
  args.AddConfig("compression.budget", &budget_text,
                 "map bytes: a fraction of the uncompressed map (0 < b < 1, or 1.5%) or a "
                 "size (200000B, 50kB = 50,000 B, 1.5MB, 64KiB)");
  args.AddConfig("compression.cells_per_image", &options.cells_per_image,
                 "q, grid cells per image (hybrid)");
  args.AddConfig("compression.min_cell_points", &options.min_cell_points,
                 "fewer cells per image when the budget gives a cell fewer observations "
                 "(hybrid; 0: always q)");
  args.AddConfig("compression.K", &options.K, "points each image should see (ceil(K/q) per cell)");
  args.AddConfig("compression.budget_cover", &options.budget_cover,
                 "cap the need of a cell / image at what the full-point budget can cover");
  args.AddConfig("compression.beta", &options.beta, "selected points per word at which alpha = 0");
  args.AddConfig("compression.full_share", &options.full_share,
                 "share of the point budget for full points (hybrid)");
  std::string compressed_order = CompressedOrderName(options.compressed_order);
  args.AddConfig("compression.compressed_order", &compressed_order,
                 "cover (greedy cover of the images) | track (most observing images first) | "
                 "occupancy (rarest word first); hybrid");
  args.AddConfig("compression.kcd_distance", &options.kcd_distance,
                 "kcd: descriptor distance at which the penalty vanishes");
  args.AddConfig("compression.position_tolerance", &options.position_tolerance,
                 "positions on a 16-bit grid when its rounding is at most this angle (rad) at "
                 "the median observation depth, float32 otherwise (0: always float32)");
  args.AddConfig("compression.seed", &options.seed, "tie-breaking / random seed");
  if (!args.Parse(argc, argv)) return;
  options.method = CompressionMethodFromName(method);
  options.compressed_order = CompressedOrderFromName(compressed_order);
  options.SetBudget(budget_text);
  options.Check();
  RunCompress(inputs, options, output, StderrProgress("compress"));
}

}  // namespace
}  // namespace hybridmap

int main(int argc, char** argv) {
  return hybridmap::RunTool("compress", [&] { hybridmap::Run(argc, argv); });
}
