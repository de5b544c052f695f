// Scene compression for visual localization: choose which 3D points of an SfM
// model a localization map keeps, under a byte budget.
//
// Methods (CompressionMethod):
//  - kHybrid: Camposeco, Cohen, Pollefeys, Sattler, "Hybrid Scene Compression
//    for Visual Localization", CVPR 2019, Section 3. Full points by a weighted
//    K-cover over image grid cells (Eq. 3) with the word-occupancy weight
//    alpha(p) = 1 - |P'_w| / beta (Eq. 2); compressed points (position + word)
//    from the rest, longest tracks first (the paper's lowest word occupancy
//    first, Section 3.2, as an option; CompressionOptions::compressed_order).
//  - kKCover: Li, Snavely, Huttenlocher, ECCV 2010: K-cover over whole images,
//    gain = number of not-yet-covered images observing the point.
//  - kKCD: Cao & Snavely, CVPR 2014 style: K-cover over whole images whose
//    weight penalises a candidate by its explicit L2 descriptor distance to the
//    nearest already-selected point, alpha = min(1, d_min / kcd_distance).
//  - kRandom: uniformly random full points (seeded), same bytes.
//  - kNone: every point full (the uncompressed reference).
// kKCover, kKCD and kRandom keep full points only, like the papers they stand
// for; only kHybrid stores compressed points.
//
// Greedy covering (all K-cover methods). An "element" is an image cell (hybrid)
// or an image (kcover, kcd); it is covered once `need` selected points observe
// it, need = ceil(K / q) for cells and K for images. The gain of a point is
// weight(p) * (number of its observations in not-yet-covered elements). Both
// factors only decrease as points are selected, so the greedy is evaluated
// lazily with a max-heap of stale gains (upper bounds): the top is recomputed
// and taken only if it still beats the next stale key. When no candidate has a
// positive gain (typically: every element is covered) and budget remains, a
// new covering round starts with all elements uncovered again; word occupancy
// (hybrid) and selected descriptors (kcd) carry over. If even a fresh round
// gives no positive gain (every remaining point sits in a word holding beta
// selected points), full selection stops and, for hybrid, the unspent full
// budget goes to compressed points. With budget_cover, need is first capped
// at what the budget can cover (CompressionOptions::budget_cover); with
// min_cell_points, a hybrid budget too small to fill the grid's cells splits
// the images into fewer cells.
//
// Tie-breaking (deterministic for a given seed): equal gains are broken by a
// seeded random permutation of the point indices (lower rank first), so ties do
// not favour the order in which the scene happens to list its points. Compressed
// points are ordered by CompressionOptions::compressed_order, ties by seeded
// rank ascending.
//
// Budget. Costs come from the map layout (see map_file.h): a full point costs
// full_point_bytes + image_ref_bytes * (number of distinct observing images),
// a compressed point compressed_point_bytes. A point that does not fit in the
// remaining budget is skipped (it can never fit later) and selection goes on
// with cheaper points, so the budget is filled as far as whole points allow and
// is never exceeded.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "hybridmap/scene/scene.h"
#include "hybridmap/util/types.h"

namespace hybridmap {

enum class CompressionMethod { kHybrid, kKCover, kKCD, kRandom, kNone };

// Order in which hybrid fills its compressed-point budget (the points left
// after full selection; CompressionOptions::compressed_order).
enum class CompressedOrder {
  // First the longest-track candidate of each word (most observing database
  // images), longest first; then the rest in the kOccupancy order.
  kTrack,
  // The paper's (Section 3.2): lowest scene-wide word occupancy first, then
  // more observing images, then seeded rank.
  kOccupancy,
  // A greedy cover of the database images: each image should see the
  // compressed observations the budget holds at the mean track length
  // (budget / compressed point bytes * mean track / images), a point's gain
  // is its observations in images not yet covered times its word's weight
  // alpha = 1 - |W'_w| / beta (W'_w: compressed points selected in its word);
  // covering rounds as for full points; leftover budget in the kOccupancy
  // order.
  kCover,
};

// "hybrid", "kcover", "kcd", "random", "none".
std::string CompressionMethodName(CompressionMethod method);
// Inverse of CompressionMethodName; throws std::invalid_argument.
CompressionMethod CompressionMethodFromName(const std::string& name);
// "track", "occupancy", "cover"; and the inverse (throws std::invalid_argument).
std::string CompressedOrderName(CompressedOrder order);
CompressedOrder CompressedOrderFromName(const std::string& name);

// Defaults must agree with the `compression:` block of
// schemas/config.schema.yaml (checked by the tests via `compress
// --print-defaults`).
struct CompressionOptions {
  // Selection method.
  CompressionMethod method = CompressionMethod::kHybrid;
  // Map bytes as a fraction of the uncompressed map's bytes (every point
  // full), 0 < budget < 1; 0 when the budget is a size (budget_size_bytes).
  // Ignored by kNone. Config `compression.budget` sets this field or the
  // next one through SetBudget (ParseBudget).
  double budget = 0.015;
  // Map bytes as an absolute size of the whole file (> 0), or 0 when the
  // budget is a fraction.
  int64_t budget_size_bytes = 0;
  // q: equal-area cells per database image, laid out as rows x cols with rows
  // the largest divisor of q not above sqrt(q) (4 -> 2x2, 6 -> 2x3).
  int cells_per_image = 4;
  // Fewest selected observations a grid cell should get from the full-point
  // budget (hybrid); 0: always cells_per_image cells. When the budget affords
  // an image fewer than cells_per_image * min_cell_points observations (n t /
  // I, as in budget_cover), the images are split into clamp(floor(n t / (I *
  // min_cell_points)), 1, cells_per_image) cells. With one or two selected
  // points per cell the cover fills every cell with whatever points it holds,
  // short tracks included, where whole images keep the long tracks a query
  // shares: DTU scan37 at 0.3% of the point bytes registers 11 of 16 queries
  // with 2x2 cells and 15 with whole images (tests/benchmarks/
  // bench_operating_point.py --budget-basis points).
  int min_cell_points = 4;
  // K: selected points each database image should see; a cell needs
  // ceil(K / q) of them (hybrid), an image K (kcover, kcd).
  int K = 100;
  // Cap the need of an element at what the full-point budget can cover
  // (all K-cover methods): need' = clamp(floor(n * t / E), 1, need), with n =
  // full budget / mean full-point cost, t the mean observations per point and
  // E the elements (cells or images). At small budgets K = 100 asks for far
  // more than the budget holds (temple at 3%: ~66 full points for 128 cells
  // needing 25 each), and the greedy then keeps taking long-track points of
  // the best-connected images, leaving weakly connected images with none;
  // with the cap each covering round covers every element a little, and the
  // rounds repeat (config compression.budget_cover).
  bool budget_cover = true;
  // beta: selected points per visual word at which alpha reaches 0 (Eq. 2).
  int beta = 10;
  // Share of the point budget spent on full points (hybrid); the rest, plus
  // whatever full selection leaves unspent, goes to compressed points.
  double full_share = 0.75;
  // Which of the remaining points become compressed points (hybrid). A
  // compressed point only adds inliers to a hypothesis when the query sees
  // it. The paper's occupancy order keeps multi-matches few but, at budgets
  // of fewer compressed points than words, spends them all on rare-word
  // points of short tracks that queries seldom see; kTrack gives each word
  // its longest-track point first (DTU scan37 at 0.2% of the point bytes: 15
  // of 16 queries against 13 with kOccupancy), but gathers the compressed
  // points where the tracks are long: templeRing at 0.75% of the point bytes
  // has 0-3 of its 88 compressed points in 6 of its 32 images and 49-70 in
  // 11, and queries near the former register on full points alone.
  // kCover spreads them over the images. Measured (tests/benchmarks/
  // bench_operating_point.py --query-split all: the four shared scenes,
  // every image a query once): at 0.5-10% of the map bytes 906
  // registrations against 885 for kTrack (one more than 5 degrees off
  // either way), templeRing's B90 1.5% against 2%; at 0.05-3% of the point
  // bytes 1,492 against 1,415 (10 off against 3, 8 of them templeRing's at
  // 0.35-0.75%). At 1.5% of the 1.9M-point synthetic map a query gets 29K
  // multi-matches instead of 12K (bench_localization_scale.py).
  CompressedOrder compressed_order = CompressedOrder::kCover;
  // kcd: L2 distance between uint8 SIFT descriptors (norm ~512) at and above
  // which a candidate is not penalised; alpha = min(1, d_min / kcd_distance).
  double kcd_distance = 200.0;
  // Seed of tie-breaking ranks (all methods) and of kRandom.
  uint64_t seed = 0;
  // Largest rounding of the stored positions, as an angle (radians) at the
  // scene's median observation depth. Positions are stored on a 16-bit grid
  // over the scene points' bounding box (6 bytes a point instead of 12 as
  // float32: a compressed point costs 10 bytes instead of 16) when the grid's
  // worst rounding, half its step's diagonal, stays within this angle, and as
  // float32 otherwise (map_builder.h ChoosePositionGrid). 1e-4 rad is 0.15 px
  // at a 1,500 px focal length, against RANSAC's 3.2 px inlier threshold; the
  // shared scenes' grids round by 1.1e-5 to 2.4e-5 rad. 0: always float32.
  double position_tolerance = 1e-4;

  // Throws std::invalid_argument naming the field and its value.
  void Check() const;

  // Sets budget / budget_size_bytes from the config text (ParseBudget).
  void SetBudget(const std::string& text);
  // The budget as config text: "0.015" (fraction, shortest exact decimal)
  // or "50000B" (size); ParseBudget(BudgetText()) gives the same budget.
  std::string BudgetText() const;
};

// `compression.budget` parsed: exactly one of the two is set.
struct BudgetSpec {
  double fraction = 0;  // 0 < fraction < 1, or 0
  int64_t bytes = 0;    // > 0, or 0
};

// Parses `compression.budget`:
//  - a fraction of the uncompressed map, 0 < b < 1: "0.015", "1.5e-2";
//  - a percentage, 0 < p < 100: "1.5%";
//  - a size, a non-negative decimal number and a unit: "200000B", "50kB" /
//    "50KB" (decimal: 1 kB = 1000 B), "1.5MB" (10^6 B), "1GB" (10^9 B), or
//    binary "64KiB" (1024 B), "MiB" (2^20), "GiB" (2^30); fractional bytes
//    are rounded down, at least 1 byte. Units are case-sensitive (b is not
//    accepted: bits are not bytes); blanks around the number and unit are
//    allowed. A bare number >= 1 is rejected (a size needs a unit).
// Throws std::invalid_argument "compression.budget = '<text>': <why>".
BudgetSpec ParseBudget(const std::string& text);

// Bytes per point in the map file (derived from its layout, map_file.h).
struct PointCosts {
  // Full point without its image list: position, descriptor, word, CSR offset.
  int64_t full_point_bytes = 0;
  // Each observing image of a full point.
  int64_t image_ref_bytes = 0;
  // Compressed point: position and word.
  int64_t compressed_point_bytes = 0;
};

// What compression needs of a scene: the visibility graph as CSR tracks with
// 2D positions, image sizes, per-point words and mean descriptors.
struct CompressionProblem {
  // Visibility graph: tracks.offsets, tracks.image_index (sorted per point)
  // and tracks.keypoint (pixels) are used; tracks.descriptor and
  // tracks.point2D_index are not (may be empty).
  SceneTracks tracks;
  // [I] image width and height in pixels.
  std::vector<Eigen::Vector2i> image_size;
  // [P] visual word of each point's mean descriptor, in [0, num_words).
  std::vector<int32_t> point_word;
  // Number of words of the vocabulary.
  int32_t num_words = 0;
  // [P, 128] mean descriptors; needed by kKCD only (may have 0 rows
  // otherwise).
  DescriptorMatrix point_descriptor;

  int64_t NumPoints() const { return tracks.num_points(); }
  int64_t NumObservations() const { return tracks.num_observations(); }
  int32_t NumImages() const { return static_cast<int32_t>(image_size.size()); }

  // Throws std::invalid_argument naming the inconsistent field.
  void Check() const;
};

// Number of distinct observing images of every point (the length of the image
// list a full point stores).
std::vector<int32_t> CountObservingImages(const CompressionProblem& problem);

struct CompressionResult {
  // Selected full / compressed points (indices into the scene), in selection
  // order; disjoint.
  std::vector<int64_t> full_points;
  std::vector<int64_t> compressed_points;
  // Byte budget for points (map budget minus the layout's fixed bytes), its
  // split, and what was used.
  int64_t point_budget_bytes = 0;
  int64_t full_budget_bytes = 0;
  int64_t full_bytes_used = 0;
  int64_t compressed_bytes_used = 0;
  // Covering rounds started (0 for kRandom and kNone).
  int num_rounds = 0;
  // Grid cells per image the hybrid cover used (CompressionOptions::
  // min_cell_points); 0 for the other methods.
  int cells_per_image = 0;
  // Gain recomputations of the lazy greedy.
  int64_t num_gain_evaluations = 0;
};

// Selects points for a given point budget in bytes (the map budget minus the
// map's fixed bytes; see map_builder.h ComputeByteBudget). kNone ignores it.
// Throws std::invalid_argument on bad options or problem (kKCD without
// descriptors, a negative budget).
CompressionResult SelectPoints(const CompressionProblem& problem, const CompressionOptions& options,
                               const PointCosts& costs, int64_t point_budget_bytes);

// Grid cell of a keypoint in an image split into `cells_per_image` cells,
// in [0, cells_per_image); row-major over (rows x cols), see
// CompressionOptions::cells_per_image. Positions outside the image are clamped.
int CellOfKeypoint(float x, float y, const Eigen::Vector2i& image_size, int cells_per_image);

}  // namespace hybridmap
