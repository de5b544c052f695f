// localize: map.h5 + queries.h5 -> poses.txt + localization.csv.
// Thin entry: parses arguments into LocalizationOptions and calls RunLocalize
// (hybridmap/stages/localize.h). Defaults are the options
// structs' in-class defaults, mirrored in schemas/config.schema.yaml
// (localization block; word assignment under vocabulary).
#include "hybridmap/stages/localize.h"

#include <cstdio>
#include <string>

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
      "with P3P / P4Pf, Ceres refinement; or Active Search with P3P / P6P-DLT); writes poses.txt "
      "and localization.csv.");
  args.Add("map", &inputs.map, "map.h5 (schemas/map_h5.md)", true);
  args.Add("queries", &inputs.queries, "queries.h5 (schemas/queries_h5.md)", true);
  args.Add("vocabulary", &inputs.vocabulary,
           "vocabulary.h5; default: the map's vocabulary_path attribute");
  args.Add("poses", &outputs.poses, "output poses.txt (name qw qx qy qz tx ty tz, cam_from_world)",
           true);
  args.Add("csv", &outputs.csv, "output localization.csv (one row per query)", true);
  args.AddConfig("localization.mode", &o.mode,
                 "localization method: hybrid (VPS + multi-matches) or active_search (Sattler et "
                 "al. TPAMI 2017)");
  ActiveSearchOptions& as = o.active_search;
  args.AddConfig("localization.active_search_strategy", &as.strategy,
                 "Active Search prioritisation: combined (one queue), direct or afterwards");
  args.AddConfig("localization.active_search_num_neighbors", &as.num_neighbors,
                 "N_3D, 3D neighbours proposed for 3D-to-2D matching per 2D-to-3D match");
  args.AddConfig("localization.active_search_ratio_test", &as.ratio_test,
                 "ratio test of 3D-to-2D matching");
  args.AddConfig("localization.active_search_level_small", &as.level_small,
                 "coarse vocabulary level of 3D-to-2D matching for queries with few features");
  args.AddConfig("localization.active_search_level_large", &as.level_large,
                 "coarse vocabulary level of 3D-to-2D matching for queries with many features");
  args.AddConfig("localization.active_search_level_feature_threshold", &as.level_feature_threshold,
                 "queries with at least this many features use level_large");
  args.AddConfig("localization.active_search_point_filter", &as.point_filter,
                 "drop 3D-to-2D candidates sharing no image / camera set with the matched point");
  args.AddConfig(
      "localization.active_search_ransac_prefilter", &as.ransac_prefilter,
      "keep only matches in the largest connected component of their visibility subgraph");
  args.AddConfig(
      "localization.active_search_camera_sets", &as.camera_sets,
      "visibility filters on camera sets (k nearest images, greedy set cover) instead of images");
  args.AddConfig("localization.active_search_camera_set_k", &as.camera_set_k,
                 "k, nearest images clustered into a camera set");
  args.AddConfig("localization.active_search_camera_set_max_angle", &as.camera_set_max_angle_deg,
                 "maximal viewing-direction difference inside a camera set, degrees");
  args.AddConfig("localization.ratio_test", &o.matching.ratio_test,
                 "tau, Lowe ratio test of VPS matching");
  args.AddConfig("localization.ratio_test_scope", &o.matching.ratio_test_scope,
                 "neighbours of the ratio test: global (two nearest full points of the map, exact "
                 "scan) or word (two nearest in the feature's word)");
  args.AddConfig("localization.search_empty_words", &o.matching.search_empty_words,
                 "ratio_test_scope global: also search features whose word holds no full point "
                 "(last, until N_t)");
  args.AddConfig("localization.max_num_matches", &o.matching.max_num_matches,
                 "N_t, stop VPS matching after this many matched points (<= 0: no limit)");
  args.AddConfig("localization.accept_single_candidate", &o.matching.accept_single_candidate,
                 "ratio_test_scope word: accept matches in words with a single full point (no "
                 "ratio test possible)");
  args.AddConfig(
      "localization.max_multi_matches_per_feature", &o.matching.max_multi_matches_per_feature,
      "features whose word holds more compressed points get no multi-matches (0: no cap)");
  args.AddConfig(
      "localization.multi_matches", &o.pose.use_multi_matches,
      "score hypotheses on unique and multi-matches (hybrid); false: unique matches only");
  args.AddConfig("localization.inlier_threshold", &o.pose.ransac.max_error,
                 "RANSAC inlier threshold, pixels");
  args.AddConfig("localization.confidence", &o.pose.ransac.confidence,
                 "RANSAC confidence of the adaptive iteration bound");
  args.AddConfig(
      "localization.min_inlier_ratio", &o.pose.ransac.min_inlier_ratio,
      "R, assumed minimal inlier ratio: iterations bounded with max(R, min_num_inliers / |M|)");
  args.AddConfig("localization.min_ransac_iterations", &o.pose.ransac.min_num_trials,
                 "minimal RANSAC iterations");
  args.AddConfig("localization.max_ransac_iterations", &o.pose.ransac.max_num_trials,
                 "T, hard cap on RANSAC iterations");
  args.AddConfig("localization.covisibility_sampling", &o.pose.covisibility_sampling,
                 "co-visibility guided sampling of the unique matches (false: uniform)");
  args.AddConfig("localization.max_failed_draws", &o.pose.max_failed_draws,
                 "F, failed co-visibility draws before a sample is dropped");
  args.AddConfig("localization.min_num_inliers", &o.min_num_inliers,
                 "inlier query features needed to register a query");
  args.AddConfig("localization.min_inlier_spread", &o.pose.min_inlier_spread,
                 "pose acceptance: inlier keypoints' narrowest standard deviation, fraction of "
                 "the shorter image side");
  args.AddConfig("localization.refine", &o.pose.refine,
                 "Ceres refinement of the best pose on its inliers, then recount");
  args.AddConfig("localization.refine_loss", &o.pose.refinement.loss,
                 "robust loss of the refinement: cauchy, huber or trivial");
  args.AddConfig("localization.refine_loss_scale", &o.pose.refinement.loss_scale,
                 "scale of the robust loss, pixels");
  args.AddConfig("localization.refine_max_iterations", &o.pose.refinement.max_num_iterations,
                 "Ceres iterations per refinement");
  args.AddConfig("localization.refine_rounds", &o.pose.refinement.max_num_rounds,
                 "refine / recount rounds (repeated while the inliers grow)");
  args.AddConfig("localization.p4pf_solver", &o.pose.p4pf.solver,
                 "unknown focal: P4Pf solver, minimal (default), macaulay or search");
  args.AddConfig("localization.p4pf_min_focal", &o.pose.p4pf.min_focal,
                 "P4Pf focal search range, lower end, in units of the guessed focal");
  args.AddConfig("localization.p4pf_max_focal", &o.pose.p4pf.max_focal,
                 "P4Pf focal search range, upper end, in units of the guessed focal");
  args.AddConfig("localization.p4pf_focal_samples", &o.pose.p4pf.num_focal_samples,
                 "P4Pf focal samples seeding the P3P + LM search");
  args.AddConfig("localization.seed", &o.seed, "base seed of the per-query RANSAC seeds");
  args.AddConfig("localization.query_assignment", &o.query_assignment,
                 "query word assignment: tree (vocabulary-tree descent), forest (kd-forest, "
                 "query_checks) or exact (scan of all words)");
  args.AddConfig("localization.query_tree_beam", &o.tree_words.beam,
                 "query_assignment tree: nodes kept per tree level");
  args.AddConfig("vocabulary.trees", &o.words.trees, "kd-trees of the query word assignment");
  args.AddConfig("localization.query_checks", &o.words.checks,
                 "query_assignment forest: word centres compared per query descriptor");
  args.AddConfig("vocabulary.seed", &o.words.seed, "seed of the word-assignment kd-forest");
  args.Add("threads", &o.threads,
           "queries localized in parallel (<= 0: all cores); results do not depend on it");
  if (!args.Parse(argc, argv)) return;
  o.matching.multi_matches = o.pose.use_multi_matches;
  const auto results = RunLocalize(inputs, o, outputs);
  size_t registered = 0, bad = 0;
  for (const auto& r : results) {
    registered += r.registered ? 1 : 0;
    bad += r.error.empty() ? 0 : 1;
  }
  std::fprintf(stderr, "localize: %zu / %zu queries registered (%zu bad queries)\n", registered,
               results.size(), bad);
}

}  // namespace
}  // namespace hybridmap

int main(int argc, char** argv) {
  return hybridmap::RunTool("localize", [&] { hybridmap::RunLocalizeTool(argc, argv); });
}
