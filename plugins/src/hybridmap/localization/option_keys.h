// The config keys of LocalizationOptions, written once for every front end:
// the localize tool's command line (`--localization.ratio_test`, plugins/
// tools/localize.cc) and the attributes of the Python binding's
// LocalizationOptions (`ratio_test`, plugins/python/hybridmap_native.cc).
// Keys and defaults mirror the `localization` block of
// schemas/config.schema.yaml (query word assignment also reads two keys of
// the `vocabulary` block).
#pragma once

#include "hybridmap/localization/localizer.h"

namespace hybridmap {

// Calls `visit(key, help, access)` once per option, in the schema's order.
// `key` is the config key ("localization.ratio_test", "vocabulary.trees");
// `access(options)` returns a reference to the field, const for a const
// LocalizationOptions.
template <typename Visitor>
void ForEachLocalizationOption(Visitor&& visit) {
#define HYBRIDMAP_LOCALIZATION_OPTION(key, member, help) \
  visit(                                                 \
      key, help, [](auto& o) -> auto& { return o.member; })
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.mode", mode,
      "localization method: hybrid (VPS + multi-matches) or active_search (Sattler et al. TPAMI "
      "2017)");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.active_search_strategy", active_search.strategy,
      "Active Search prioritisation: combined (one queue), direct or afterwards");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.active_search_num_neighbors", active_search.num_neighbors,
      "N_3D, 3D neighbours proposed for 3D-to-2D matching per 2D-to-3D match");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.active_search_ratio_test", active_search.ratio_test,
                                "ratio test of 3D-to-2D matching");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.active_search_level_small", active_search.level_small,
      "coarse vocabulary level of 3D-to-2D matching for queries with few features");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.active_search_level_large", active_search.level_large,
      "coarse vocabulary level of 3D-to-2D matching for queries with many features");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.active_search_level_feature_threshold",
                                active_search.level_feature_threshold,
                                "queries with at least this many features use level_large");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.active_search_point_filter", active_search.point_filter,
      "drop 3D-to-2D candidates sharing no image / camera set with the matched point");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.active_search_ransac_prefilter", active_search.ransac_prefilter,
      "keep only matches in the largest connected component of their visibility subgraph");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.active_search_camera_sets", active_search.camera_sets,
      "visibility filters on camera sets (k nearest images, greedy set cover) instead of images");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.active_search_camera_set_k",
                                active_search.camera_set_k,
                                "k, nearest images clustered into a camera set");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.active_search_camera_set_max_angle", active_search.camera_set_max_angle_deg,
      "maximal viewing-direction difference inside a camera set, degrees");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.ratio_test", matching.ratio_test,
                                "tau, Lowe ratio test of VPS matching");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.ratio_test_scope", matching.ratio_test_scope,
      "neighbours of the ratio test: global (two nearest full points of the map, exact scan) or "
      "word (two nearest in the feature's word)");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.search_empty_words", matching.search_empty_words,
      "ratio_test_scope global: also search features whose word holds no full point (last, "
      "until N_t)");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.ratio_test_cell_points", matching.ratio_test_cell_points,
      "ratio_test_scope global: least average full points of a vocabulary-tree cell the two "
      "nearest are searched in (0: the whole map)");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.max_num_matches", matching.max_num_matches,
      "N_t, stop VPS matching after this many matched points (<= 0: no limit)");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.retry_without_limit", retry_without_limit,
      "when N_t stopped the matching and the pose is not accepted, match every feature and "
      "estimate again");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.accept_single_candidate", matching.accept_single_candidate,
      "ratio_test_scope word: accept matches in words with a single full point (no ratio test "
      "possible)");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.max_multi_matches_per_feature", matching.max_multi_matches_per_feature,
      "features whose word holds more compressed points get no multi-matches (0: no cap)");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.multi_matches", pose.use_multi_matches,
      "score hypotheses on unique and multi-matches (hybrid); false: unique matches only");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.inlier_threshold", pose.ransac.max_error,
                                "RANSAC inlier threshold, pixels");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.confidence", pose.ransac.confidence,
                                "RANSAC confidence of the adaptive iteration bound");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.min_inlier_ratio", pose.ransac.min_inlier_ratio,
      "R, assumed minimal inlier ratio: iterations bounded with max(R, min_num_inliers / |M|)");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.min_ransac_iterations", pose.ransac.min_num_trials,
                                "minimal RANSAC iterations");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.max_ransac_iterations", pose.ransac.max_num_trials,
                                "T, hard cap on RANSAC iterations");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.covisibility_sampling", pose.covisibility_sampling,
      "co-visibility guided sampling of the unique matches (false: uniform)");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.sampling_weights", pose.sampling_weights,
      "draws of co-visibility sampling: ratio (in proportion to the ratio-test margin) or uniform");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.sampling_weight_floor", pose.sampling_weight_floor,
                                "least sampling weight of a match (ratio weights)");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.min_num_inliers", min_num_inliers,
                                "inlier query features needed to register a query");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.min_inlier_spread", pose.min_inlier_spread,
      "pose acceptance: inlier keypoints' narrowest standard deviation, fraction of the shorter "
      "image side");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.max_rotation_uncertainty_deg", pose.max_rotation_uncertainty_deg,
      "pose acceptance: largest rotation deviation (degrees, at the inliers' reprojection noise, "
      "at least 0.5 px) with the most influential inlier left out; 0: not checked");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.refine", pose.refine,
      "Levenberg-Marquardt refinement of the best pose on its inliers, then recount");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.refine_loss", pose.refinement.loss,
                                "robust loss of the refinement: cauchy, huber or trivial");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.refine_loss_scale", pose.refinement.loss_scale,
                                "scale of the robust loss, pixels");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.refine_max_iterations",
                                pose.refinement.max_num_iterations,
                                "Levenberg-Marquardt iterations per refinement");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.refine_rounds", pose.refinement.max_num_rounds,
                                "refine / recount rounds (repeated while the inliers grow)");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.p4pf_solver", pose.p4pf.solver,
      "unknown focal: P4Pf solver, minimal (default), macaulay or search");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.p4pf_min_focal", pose.p4pf.min_focal,
      "P4Pf focal search range, lower end, in units of the guessed focal");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.p4pf_max_focal", pose.p4pf.max_focal,
      "P4Pf focal search range, upper end, in units of the guessed focal");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.p4pf_focal_samples", pose.p4pf.num_focal_samples,
                                "P4Pf focal samples seeding the P3P + LM search");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.seed", seed,
                                "base seed of the per-query RANSAC seeds");
  HYBRIDMAP_LOCALIZATION_OPTION(
      "localization.query_assignment", query_assignment,
      "query word assignment: tree (vocabulary-tree descent), forest (kd-forest, query_checks) "
      "or exact (scan of all words)");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.query_tree_beam", tree_words.beam,
                                "query_assignment tree: nodes kept per tree level");
  HYBRIDMAP_LOCALIZATION_OPTION("vocabulary.trees", words.trees,
                                "kd-trees of the query word assignment");
  HYBRIDMAP_LOCALIZATION_OPTION("localization.query_checks", words.checks,
                                "query_assignment forest: word centres compared per query "
                                "descriptor");
  HYBRIDMAP_LOCALIZATION_OPTION("vocabulary.seed", words.seed,
                                "seed of the word-assignment kd-forest");
#undef HYBRIDMAP_LOCALIZATION_OPTION
}

}  // namespace hybridmap
