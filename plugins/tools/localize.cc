// localize: map.h5 + queries.h5 -> poses.txt + localization.csv.
// Thin entry: parses arguments into LocalizationOptions (the config keys of
// hybridmap/localization/option_keys.h) and calls RunLocalize
// (hybridmap/stages/localize.h). Defaults are the options structs' in-class
// defaults, mirrored in schemas/config.schema.yaml (localization block; word
// assignment under vocabulary).
#include "hybridmap/stages/localize.h"

#include <cstdio>
#include <string>

#include "hybridmap/localization/option_keys.h"
#include "hybridmap/retrieval/quantized_words.h"
#include "hybridmap/util/cli.h"

namespace hybridmap {
namespace {

void RunLocalizeTool(int argc, char** argv) {
  LocalizeInputs inputs;
  LocalizeOutputs outputs;
  LocalizationOptions o;
  ArgParser args(
      "localize",
      "Localizes every query of queries.h5 against a hybrid map (VPS matching, multi-match RANSAC "
      "with P3P / P4Pf, Levenberg-Marquardt refinement; or Active Search with P3P / P6P-DLT); "
      "writes poses.txt and localization.csv.");
  args.Add("map", &inputs.map, "map.h5 (schemas/map_h5.md)", true);
  args.Add("queries", &inputs.queries, "queries.h5 (schemas/queries_h5.md)", true);
  args.Add("vocabulary", &inputs.vocabulary,
           "vocabulary.h5; default: the map's vocabulary_path attribute");
  args.Add("poses", &outputs.poses, "output poses.txt (name qw qx qy qz tx ty tz, cam_from_world)",
           true);
  args.Add("csv", &outputs.csv, "output localization.csv (one row per query)", true);
  ForEachLocalizationOption([&](const char* key, const char* help, auto access) {
    args.AddConfig(key, &access(o), help);
  });
  args.Add("threads", &o.threads,
           "queries localized in parallel (<= 0: all cores); results do not depend on it");
  if (!args.Parse(argc, argv)) return;
  const auto results = RunLocalize(inputs, o, outputs);
  size_t registered = 0, bad = 0;
  for (const auto& r : results) {
    registered += r.registered ? 1 : 0;
    bad += r.error.empty() ? 0 : 1;
  }
  // The descriptor kernel decides most of the time of word assignment and
  // matching (DTU scan37 at 1.5%: 8.6 ms a query on a machine with AVX-512
  // VNNI, 36 ms on one with AVX2 only), so timings should name it.
  std::fprintf(stderr,
               "localize: %zu / %zu queries registered (%zu bad queries; %s descriptor kernels)\n",
               registered, results.size(), bad, ScoreKernelName(ScoreKernel::kAuto).c_str());
}

}  // namespace
}  // namespace hybridmap

int main(int argc, char** argv) {
  return hybridmap::RunTool("localize", [&] { hybridmap::RunLocalizeTool(argc, argv); });
}
