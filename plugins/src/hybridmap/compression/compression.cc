#include "hybridmap/compression/compression.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace hybridmap {
namespace {

template <typename T>
[[noreturn]] void ThrowField(const std::string& field, const T& value,
                             const std::string& requirement) {
  std::ostringstream msg;
  msg << field << " = " << value << ": " << requirement;
  throw std::invalid_argument(msg.str());
}

// SplitMix64 (Steele, Lea, Flood 2014): a fixed, portable generator, so a seed
// gives the same selection with every standard library.
uint64_t SplitMix64(uint64_t* state) {
  uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// rank[p]: position of point p in a seeded uniformly random permutation.
std::vector<uint32_t> SeededRanks(int64_t n, uint64_t seed) {
  std::vector<uint32_t> rank(n);
  for (int64_t i = 0; i < n; ++i) rank[i] = static_cast<uint32_t>(i);
  uint64_t state = seed;
  for (int64_t i = n - 1; i > 0; --i) {
    const uint64_t j = static_cast<uint64_t>(
        (static_cast<unsigned __int128>(SplitMix64(&state)) * static_cast<uint64_t>(i + 1)) >> 64);
    std::swap(rank[i], rank[j]);
  }
  return rank;
}

void GridShape(int cells_per_image, int* rows, int* cols) {
  int r = 1;
  for (int d = 1; d * d <= cells_per_image; ++d) {
    if (cells_per_image % d == 0) r = d;
  }
  *rows = r;
  *cols = cells_per_image / r;
}

// Which element (cell or image) each observation covers.
struct CoverSpec {
  std::vector<int32_t> element_of_observation;
  int32_t num_elements = 0;
  int32_t need = 0;  // selected observations that cover an element
};

CoverSpec ImageCover(const CompressionProblem& problem, int K) {
  CoverSpec spec;
  spec.element_of_observation = problem.tracks.image_index;
  spec.num_elements = problem.NumImages();
  spec.need = K;
  return spec;
}

CoverSpec CellCover(const CompressionProblem& problem, int cells_per_image, int K) {
  CoverSpec spec;
  const int64_t num_obs = problem.NumObservations();
  spec.element_of_observation.resize(num_obs);
  for (int64_t o = 0; o < num_obs; ++o) {
    const int32_t image = problem.tracks.image_index[o];
    spec.element_of_observation[o] =
        image * cells_per_image + CellOfKeypoint(problem.tracks.keypoint(o, 0),
                                                 problem.tracks.keypoint(o, 1),
                                                 problem.image_size[image], cells_per_image);
  }
  spec.num_elements = problem.NumImages() * cells_per_image;
  spec.need = (K + cells_per_image - 1) / cells_per_image;
  return spec;
}

// Observations of the full points `budget` holds at their mean cost and mean
// track length (n t in CompressionOptions::budget_cover).
double BudgetObservations(const CompressionProblem& problem, const std::vector<int32_t>& num_images,
                          const PointCosts& costs, int64_t budget) {
  const int64_t num_points = problem.NumPoints();
  if (num_points == 0) return 0;
  double cost = 0;
  for (int64_t p = 0; p < num_points; ++p) {
    cost += static_cast<double>(costs.full_point_bytes + costs.image_ref_bytes * num_images[p]);
  }
  cost /= static_cast<double>(num_points);
  const double points = static_cast<double>(budget) / cost;
  const double track = static_cast<double>(problem.NumObservations()) / num_points;
  return points * track;
}

// Cells per image of the hybrid cover (CompressionOptions::min_cell_points),
// from the budget's BudgetObservations.
int BudgetCellsPerImage(const CompressionProblem& problem, const CompressionOptions& options,
                        double observations) {
  if (options.min_cell_points == 0 || problem.NumImages() == 0) return options.cells_per_image;
  const double per_image = observations / static_cast<double>(problem.NumImages());
  const double cells = std::floor(per_image / options.min_cell_points);
  return static_cast<int>(std::clamp(cells, 1.0, static_cast<double>(options.cells_per_image)));
}

// The need of an element when `observations` are spread over `num_elements`
// (> 0): floor(observations / num_elements), clamped to [1, cap].
int NeedForObservations(double observations, int32_t num_elements, int cap) {
  const double need = std::floor(observations / static_cast<double>(num_elements));
  return static_cast<int>(std::clamp(need, 1.0, static_cast<double>(cap)));
}

// CompressionOptions::budget_cover: caps the need of `spec` at what the
// budget's BudgetObservations cover.
CoverSpec WithBudgetCover(CoverSpec spec, const CompressionProblem& problem,
                          const CompressionOptions& options, double observations) {
  if (!options.budget_cover || problem.NumPoints() == 0 || spec.num_elements == 0) return spec;
  spec.need = NeedForObservations(observations, spec.num_elements, spec.need);
  return spec;
}

// Lazy greedy weighted K-cover with covering rounds (see compression.h),
// appending the selected points to *selected and returning the bytes they
// cost. cost(p) > 0 is a point's bytes, min_cost the least of them;
// weight(p) >= 0 must not increase as points are selected; on_select(p) is
// called after each selection.
template <typename CostFn, typename WeightFn, typename OnSelectFn>
int64_t GreedyCover(const CompressionProblem& problem, const CoverSpec& spec,
                    const std::vector<int32_t>& num_images, const std::vector<uint32_t>& rank,
                    int64_t min_cost, int64_t budget, CostFn&& cost, WeightFn&& weight,
                    OnSelectFn&& on_select, std::vector<int64_t>* selected,
                    CompressionResult* result) {
  struct Entry {
    double gain;
    uint32_t rank;
    int32_t point;
  };
  // Max-heap order: larger gain first, then lower rank.
  const auto heap_less = [](const Entry& a, const Entry& b) {
    return a.gain < b.gain || (a.gain == b.gain && a.rank > b.rank);
  };
  const int64_t num_points = problem.NumPoints();
  const auto& offsets = problem.tracks.offsets;
  const auto& element = spec.element_of_observation;
  std::vector<int32_t> count(spec.num_elements, 0);

  const auto gain = [&](int64_t p) {
    ++result->num_gain_evaluations;
    int64_t uncovered = 0;
    for (int64_t o = offsets[p]; o < offsets[p + 1]; ++o) {
      uncovered += count[element[o]] < spec.need;
    }
    if (uncovered == 0) return 0.0;
    return weight(p) * static_cast<double>(uncovered);
  };

  // Points that can cover anything at all.
  std::vector<int32_t> candidates;
  candidates.reserve(num_points);
  for (int64_t p = 0; p < num_points; ++p) {
    if (num_images[p] > 0) candidates.push_back(static_cast<int32_t>(p));
  }
  int64_t remaining = budget;
  std::vector<Entry> heap;
  std::vector<int32_t> deferred;  // zero gain in this round
  while (!candidates.empty() && remaining >= min_cost) {
    ++result->num_rounds;
    std::fill(count.begin(), count.end(), 0);
    heap.clear();
    deferred.clear();
    for (const int32_t p : candidates) {
      const double g = gain(p);
      if (g > 0) {
        heap.push_back({g, rank[p], p});
      } else {
        deferred.push_back(p);
      }
    }
    if (heap.empty()) break;  // even a fresh round gains nothing
    std::make_heap(heap.begin(), heap.end(), heap_less);
    int64_t selected_in_round = 0;
    while (!heap.empty() && remaining >= min_cost) {
      std::pop_heap(heap.begin(), heap.end(), heap_less);
      Entry top = heap.back();
      heap.pop_back();
      if (cost(top.point) > remaining) continue;  // never fits again
      top.gain = gain(top.point);
      if (top.gain <= 0) {
        deferred.push_back(top.point);
        continue;
      }
      if (!heap.empty() && heap_less(top, heap.front())) {
        heap.push_back(top);
        std::push_heap(heap.begin(), heap.end(), heap_less);
        continue;
      }
      const int64_t p = top.point;
      for (int64_t o = offsets[p]; o < offsets[p + 1]; ++o) ++count[element[o]];
      remaining -= cost(p);
      selected->push_back(p);
      ++selected_in_round;
      on_select(p);
    }
    if (selected_in_round == 0) break;
    candidates.swap(deferred);
  }
  return budget - remaining;
}

// GreedyCover of full points (they cost their descriptor and image list) into
// result->full_points and full_bytes_used.
template <typename WeightFn, typename OnSelectFn>
void GreedyCoverFull(const CompressionProblem& problem, const CoverSpec& spec,
                     const std::vector<int32_t>& num_images, const std::vector<uint32_t>& rank,
                     const PointCosts& costs, int64_t budget, WeightFn&& weight,
                     OnSelectFn&& on_select, CompressionResult* result) {
  const auto cost = [&](int64_t p) {
    return costs.full_point_bytes + costs.image_ref_bytes * num_images[p];
  };
  result->full_bytes_used =
      GreedyCover(problem, spec, num_images, rank, costs.full_point_bytes + costs.image_ref_bytes,
                  budget, cost, weight, on_select, &result->full_points, result);
}

void SelectRandom(const CompressionProblem& problem, const std::vector<int32_t>& num_images,
                  const std::vector<uint32_t>& rank, const PointCosts& costs, int64_t budget,
                  CompressionResult* result) {
  const int64_t num_points = problem.NumPoints();
  std::vector<int64_t> order(num_points);
  for (int64_t p = 0; p < num_points; ++p) order[rank[p]] = p;
  int64_t remaining = budget;
  const int64_t min_cost = costs.full_point_bytes;
  for (const int64_t p : order) {
    if (remaining < min_cost) break;
    const int64_t cost = costs.full_point_bytes + costs.image_ref_bytes * num_images[p];
    if (cost > remaining) continue;
    remaining -= cost;
    result->full_points.push_back(p);
  }
  result->full_bytes_used = budget - remaining;
}

// Section 3.2: points not selected as full, as many as fit, in the order of
// CompressionOptions::compressed_order.
void SelectCompressed(const CompressionProblem& problem, const CompressionOptions& options,
                      const std::vector<int32_t>& num_images, const std::vector<uint32_t>& rank,
                      const std::vector<uint8_t>& is_full, const PointCosts& costs, int64_t budget,
                      CompressionResult* result) {
  const int64_t num_points = problem.NumPoints();
  const CompressedOrder order = options.compressed_order;
  std::vector<uint8_t> taken = is_full;
  if (order == CompressedOrder::kCover && num_points > 0 && problem.NumImages() > 0) {
    // Each image should see the compressed observations the budget holds at
    // the mean track length (as budget_cover); a word's weight falls with the
    // compressed points it holds, alpha = 1 - |W'_w| / beta.
    CoverSpec spec = ImageCover(problem, std::numeric_limits<int>::max());
    const double observations = static_cast<double>(budget / costs.compressed_point_bytes) *
                                static_cast<double>(problem.NumObservations()) /
                                static_cast<double>(num_points);
    spec.need = NeedForObservations(observations, spec.num_elements, spec.need);
    std::vector<int32_t> in_word(problem.num_words, 0);
    const double beta = options.beta;
    const auto weight = [&](int64_t p) {
      return is_full[p] ? 0.0 : std::max(0.0, beta - in_word[problem.point_word[p]]);
    };
    const auto on_select = [&](int64_t p) { ++in_word[problem.point_word[p]]; };
    const auto cost = [&](int64_t) { return costs.compressed_point_bytes; };
    const int rounds = result->num_rounds;  // num_rounds counts the full points' rounds
    const int64_t used =
        GreedyCover(problem, spec, num_images, rank, costs.compressed_point_bytes, budget, cost,
                    weight, on_select, &result->compressed_points, result);
    result->num_rounds = rounds;
    result->compressed_bytes_used = used;
    budget -= used;
    for (const int64_t p : result->compressed_points) taken[p] = 1;
  }
  std::vector<int32_t> occupancy(problem.num_words, 0);
  for (const int32_t w : problem.point_word) ++occupancy[w];
  std::vector<int64_t> candidates;
  candidates.reserve(num_points);
  for (int64_t p = 0; p < num_points; ++p) {
    if (!taken[p]) candidates.push_back(p);
  }
  // kTrack: each word's longest-track candidate first (longest first), then
  // the occupancy order; 1 marks those candidates.
  std::vector<uint8_t> word_first;
  if (order == CompressedOrder::kTrack) {
    std::vector<int64_t> longest(problem.num_words, -1);
    for (const int64_t p : candidates) {
      int64_t& best = longest[problem.point_word[p]];
      if (best < 0 || num_images[p] > num_images[best] ||
          (num_images[p] == num_images[best] && rank[p] < rank[best])) {
        best = p;
      }
    }
    word_first.assign(num_points, 0);
    for (const int64_t p : longest) {
      if (p >= 0) word_first[p] = 1;
    }
  }
  const auto before = [&](int64_t a, int64_t b) {
    if (!word_first.empty() && word_first[a] != word_first[b]) return word_first[a] > word_first[b];
    const bool by_track = !word_first.empty() && word_first[a];
    if (by_track && num_images[a] != num_images[b]) return num_images[a] > num_images[b];
    const int32_t oa = occupancy[problem.point_word[a]];
    const int32_t ob = occupancy[problem.point_word[b]];
    if (oa != ob) return oa < ob;
    if (num_images[a] != num_images[b]) return num_images[a] > num_images[b];
    return rank[a] < rank[b];
  };
  const int64_t num_fit = std::min<int64_t>(static_cast<int64_t>(candidates.size()),
                                            budget / costs.compressed_point_bytes);
  std::nth_element(candidates.begin(), candidates.begin() + num_fit, candidates.end(), before);
  candidates.resize(num_fit);
  std::sort(candidates.begin(), candidates.end(), before);
  result->compressed_points.insert(result->compressed_points.end(), candidates.begin(),
                                   candidates.end());
  result->compressed_bytes_used += num_fit * costs.compressed_point_bytes;
}

}  // namespace

std::string CompressionMethodName(CompressionMethod method) {
  switch (method) {
    case CompressionMethod::kHybrid:
      return "hybrid";
    case CompressionMethod::kKCover:
      return "kcover";
    case CompressionMethod::kKCD:
      return "kcd";
    case CompressionMethod::kRandom:
      return "random";
    case CompressionMethod::kNone:
      return "none";
  }
  throw std::invalid_argument("unknown CompressionMethod value");
}

CompressionMethod CompressionMethodFromName(const std::string& name) {
  for (const CompressionMethod m :
       {CompressionMethod::kHybrid, CompressionMethod::kKCover, CompressionMethod::kKCD,
        CompressionMethod::kRandom, CompressionMethod::kNone}) {
    if (CompressionMethodName(m) == name) return m;
  }
  ThrowField("method", name, "must be one of hybrid, kcover, kcd, random, none");
}

std::string CompressedOrderName(CompressedOrder order) {
  switch (order) {
    case CompressedOrder::kTrack:
      return "track";
    case CompressedOrder::kOccupancy:
      return "occupancy";
    case CompressedOrder::kCover:
      return "cover";
  }
  throw std::invalid_argument("unknown CompressedOrder value");
}

CompressedOrder CompressedOrderFromName(const std::string& name) {
  for (const CompressedOrder o :
       {CompressedOrder::kTrack, CompressedOrder::kOccupancy, CompressedOrder::kCover}) {
    if (CompressedOrderName(o) == name) return o;
  }
  ThrowField("compressed_order", name, "must be one of track, occupancy, cover");
}

void CompressionOptions::Check() const {
  if (budget_size_bytes < 0) {
    ThrowField("compression.budget", std::to_string(budget_size_bytes) + "B",
               "a size must be positive");
  }
  if (budget_size_bytes > 0 && budget != 0) {
    ThrowField("compression.budget", budget,
               "give a fraction or a size (" + std::to_string(budget_size_bytes) + "B), not both");
  }
  if (budget_size_bytes == 0 && !(budget > 0 && budget < 1)) {
    ThrowField("compression.budget", budget,
               "must satisfy 0 < budget < 1 (a fraction) or be a size such as 50kB");
  }
  if (cells_per_image < 1) {
    ThrowField("cells_per_image", cells_per_image, "must be positive");
  }
  if (min_cell_points < 0) {
    ThrowField("min_cell_points", min_cell_points, "must not be negative");
  }
  if (K < 1) ThrowField("K", K, "must be positive");
  if (beta < 1) ThrowField("beta", beta, "must be positive");
  if (!(full_share > 0 && full_share <= 1)) {
    ThrowField("full_share", full_share, "must satisfy 0 < full_share <= 1");
  }
  if (!(kcd_distance > 0)) {
    ThrowField("kcd_distance", kcd_distance, "must be positive");
  }
  if (!(position_tolerance >= 0 && std::isfinite(position_tolerance))) {
    ThrowField("position_tolerance", position_tolerance, "must be finite and >= 0");
  }
}

BudgetSpec ParseBudget(const std::string& text) {
  const auto fail = [&](const std::string& why) -> BudgetSpec {
    throw std::invalid_argument("compression.budget = '" + text + "': " + why +
                                " (a fraction 0 < b < 1, a percentage such as 1.5%, or a "
                                "size such as 200000B, 50kB, 1.5MB, 64KiB)");
  };
  size_t begin = 0, end = text.size();
  while (begin < end && std::isspace(static_cast<unsigned char>(text[begin]))) ++begin;
  while (end > begin && std::isspace(static_cast<unsigned char>(text[end - 1]))) --end;
  const std::string body = text.substr(begin, end - begin);
  if (body.empty()) return fail("empty");
  // The number: digits, '.', exponent; no sign (a budget is positive).
  size_t n = 0;
  while (n < body.size() && (std::isdigit(static_cast<unsigned char>(body[n])) || body[n] == '.' ||
                             body[n] == 'e' || body[n] == 'E' ||
                             ((body[n] == '-' || body[n] == '+') && n > 0 &&
                              (body[n - 1] == 'e' || body[n - 1] == 'E')))) {
    ++n;
  }
  const std::string number = body.substr(0, n);
  size_t unit_begin = n;
  while (unit_begin < body.size() && body[unit_begin] == ' ') ++unit_begin;
  const std::string unit = body.substr(unit_begin);
  if (number.empty() ||
      (!std::isdigit(static_cast<unsigned char>(number[0])) && number[0] != '.')) {
    return fail("not a positive number");
  }
  double value = 0;
  try {
    size_t used = 0;
    value = std::stod(number, &used);
    if (used != number.size()) return fail("not a number");
  } catch (const std::exception&) {
    return fail("not a number");
  }
  if (!std::isfinite(value) || !(value > 0)) return fail("must be positive");
  BudgetSpec spec;
  if (unit.empty()) {
    if (value >= 1) return fail("a number >= 1 needs a unit: it is a size, not a fraction");
    spec.fraction = value;
    return spec;
  }
  if (unit == "%") {
    if (value >= 100) return fail("a percentage must be below 100");
    spec.fraction = value / 100;
    return spec;
  }
  struct Unit {
    const char* name;
    double bytes;
  };
  static const Unit kUnits[] = {{"B", 1},           {"kB", 1e3},          {"KB", 1e3},
                                {"MB", 1e6},        {"GB", 1e9},          {"KiB", 1024.0},
                                {"MiB", 1048576.0}, {"GiB", 1073741824.0}};
  for (const Unit& u : kUnits) {
    if (unit != u.name) continue;
    const double bytes = std::floor(value * u.bytes);
    if (bytes < 1) return fail("less than one byte");
    if (bytes > 9.0e18) return fail("too large");
    spec.bytes = static_cast<int64_t>(bytes);
    return spec;
  }
  return fail("unknown unit '" + unit + "'");
}

void CompressionOptions::SetBudget(const std::string& text) {
  const BudgetSpec spec = ParseBudget(text);
  budget = spec.fraction;
  budget_size_bytes = spec.bytes;
}

std::string CompressionOptions::BudgetText() const {
  if (budget_size_bytes > 0) return std::to_string(budget_size_bytes) + "B";
  for (int precision = 1; precision <= 17; ++precision) {
    std::ostringstream s;
    s.precision(precision);
    s << budget;
    if (std::stod(s.str()) == budget) return s.str();
  }
  std::ostringstream s;
  s.precision(17);
  s << budget;
  return s.str();
}

void CompressionProblem::Check() const {
  const std::vector<int64_t>& offsets = tracks.offsets;
  const std::vector<int32_t>& image = tracks.image_index;
  if (offsets.empty() || offsets.front() != 0) {
    throw std::invalid_argument("tracks.offsets must start with 0");
  }
  const int64_t num_points = NumPoints();
  const int64_t num_obs = NumObservations();
  if (offsets.back() != num_obs) {
    ThrowField("tracks.offsets[P]", offsets.back(),
               "must equal the number of observations " + std::to_string(num_obs));
  }
  if (tracks.keypoint.rows() != num_obs) {
    ThrowField("tracks.keypoint.rows()", tracks.keypoint.rows(),
               "must equal the number of observations " + std::to_string(num_obs));
  }
  for (const Eigen::Vector2i& size : image_size) {
    if (size.x() <= 0 || size.y() <= 0) {
      ThrowField("image_size", size.transpose(), "must be positive");
    }
  }
  for (int64_t p = 0; p < num_points; ++p) {
    if (offsets[p + 1] < offsets[p]) {
      ThrowField("tracks.offsets", p, "must not decrease (at this point)");
    }
    for (int64_t o = offsets[p]; o < offsets[p + 1]; ++o) {
      if (image[o] < 0 || image[o] >= NumImages()) {
        ThrowField("tracks.image_index[" + std::to_string(o) + "]", image[o],
                   "must be an image index below " + std::to_string(NumImages()));
      }
      if (o > offsets[p] && image[o] < image[o - 1]) {
        ThrowField("tracks.image_index[" + std::to_string(o) + "]", image[o],
                   "observations of a point must be sorted by image");
      }
    }
  }
  if (num_words < 1) ThrowField("num_words", num_words, "must be positive");
  if (static_cast<int64_t>(point_word.size()) != num_points) {
    ThrowField("point_word.size()", point_word.size(),
               "must equal the number of points " + std::to_string(num_points));
  }
  for (int64_t p = 0; p < num_points; ++p) {
    if (point_word[p] < 0 || point_word[p] >= num_words) {
      ThrowField("point_word[" + std::to_string(p) + "]", point_word[p],
                 "must be in [0, num_words = " + std::to_string(num_words) + ")");
    }
  }
  if (point_descriptor.rows() != 0 && point_descriptor.rows() != num_points) {
    ThrowField("point_descriptor.rows()", point_descriptor.rows(),
               "must equal the number of points (or be 0)");
  }
}

std::vector<int32_t> CountObservingImages(const CompressionProblem& problem) {
  const int64_t num_points = problem.NumPoints();
  std::vector<int32_t> num_images(num_points, 0);
  for (int64_t p = 0; p < num_points; ++p) {
    int32_t n = 0;
    for (int64_t o = problem.tracks.offsets[p]; o < problem.tracks.offsets[p + 1]; ++o) {
      n += o == problem.tracks.offsets[p] ||
           problem.tracks.image_index[o] != problem.tracks.image_index[o - 1];
    }
    num_images[p] = n;
  }
  return num_images;
}

int CellOfKeypoint(float x, float y, const Eigen::Vector2i& image_size, int cells_per_image) {
  int rows, cols;
  GridShape(cells_per_image, &rows, &cols);
  const auto bin = [](float v, int extent, int bins) {
    const int b = static_cast<int>(std::floor(v / extent * bins));
    return std::min(std::max(b, 0), bins - 1);
  };
  return bin(y, image_size.y(), rows) * cols + bin(x, image_size.x(), cols);
}

namespace {

// Method none: every point full.
void SelectAll(const CompressionProblem& problem, const std::vector<int32_t>& num_images,
               const PointCosts& costs, CompressionResult* result_out) {
  CompressionResult& result = *result_out;
  const int64_t num_points = problem.NumPoints();
  result.full_points.resize(num_points);
  for (int64_t p = 0; p < num_points; ++p) {
    result.full_points[p] = p;
    result.full_bytes_used += costs.full_point_bytes + costs.image_ref_bytes * num_images[p];
  }
  result.point_budget_bytes = result.full_budget_bytes = result.full_bytes_used;
}

// Method kcd: k-cover weighted by the descriptor distance to the points
// selected so far.
void SelectKCD(const CompressionProblem& problem, const CompressionOptions& options,
               const std::vector<int32_t>& num_images, const std::vector<uint32_t>& rank,
               const PointCosts& costs, int64_t point_budget_bytes, CompressionResult* result_out) {
  CompressionResult& result = *result_out;
  const int64_t num_points = problem.NumPoints();
  result.full_budget_bytes = point_budget_bytes;
  // d_min^2 of each point to the selected points compared so far, and how
  // many selected points that covers (compared lazily, on evaluation).
  std::vector<int64_t> min_dist2(num_points, std::numeric_limits<int64_t>::max());
  std::vector<int32_t> num_compared(num_points, 0);
  std::vector<uint8_t> selected_desc;
  const uint8_t* desc = problem.point_descriptor.data();
  const double threshold = options.kcd_distance;
  const auto weight = [&](int64_t p) {
    const int32_t num_selected = static_cast<int32_t>(selected_desc.size() / kDescriptorDim);
    int64_t d2 = min_dist2[p];
    for (int32_t s = num_compared[p]; s < num_selected; ++s) {
      d2 = std::min<int64_t>(
          d2, DescriptorDistanceSquared(desc + p * kDescriptorDim,
                                        selected_desc.data() + int64_t{s} * kDescriptorDim));
    }
    min_dist2[p] = d2;
    num_compared[p] = num_selected;
    if (num_selected == 0) return 1.0;
    return std::min(1.0, std::sqrt(static_cast<double>(d2)) / threshold);
  };
  const auto on_select = [&](int64_t p) {
    selected_desc.insert(selected_desc.end(), desc + p * kDescriptorDim,
                         desc + (p + 1) * kDescriptorDim);
  };
  GreedyCoverFull(
      problem,
      WithBudgetCover(ImageCover(problem, options.K), problem, options,
                      BudgetObservations(problem, num_images, costs, point_budget_bytes)),
      num_images, rank, costs, point_budget_bytes, weight, on_select, &result);
}

// Method hybrid: full points by the word-weighted cell cover within
// full_share of the budget, then compressed points with the rest.
void SelectHybrid(const CompressionProblem& problem, const CompressionOptions& options,
                  const std::vector<int32_t>& num_images, const std::vector<uint32_t>& rank,
                  const PointCosts& costs, int64_t point_budget_bytes,
                  CompressionResult* result_out) {
  CompressionResult& result = *result_out;
  const int64_t num_points = problem.NumPoints();
  result.full_budget_bytes = static_cast<int64_t>(
      std::floor(options.full_share * static_cast<double>(point_budget_bytes)));
  std::vector<int32_t> word_selected(problem.num_words, 0);
  const double beta = options.beta;
  const auto weight = [&](int64_t p) {
    // alpha(p) * beta = beta - |P'_w|: integer-valued, so ties are exact.
    return std::max(0.0, beta - word_selected[problem.point_word[p]]);
  };
  const auto on_select = [&](int64_t p) { ++word_selected[problem.point_word[p]]; };
  const double observations =
      BudgetObservations(problem, num_images, costs, result.full_budget_bytes);
  result.cells_per_image = BudgetCellsPerImage(problem, options, observations);
  GreedyCoverFull(problem,
                  WithBudgetCover(CellCover(problem, result.cells_per_image, options.K), problem,
                                  options, observations),
                  num_images, rank, costs, result.full_budget_bytes, weight, on_select, &result);
  std::vector<uint8_t> is_full(num_points, 0);
  for (const int64_t p : result.full_points) is_full[p] = 1;
  SelectCompressed(problem, options, num_images, rank, is_full, costs,
                   point_budget_bytes - result.full_bytes_used, &result);
}

}  // namespace

CompressionResult SelectPoints(const CompressionProblem& problem, const CompressionOptions& options,
                               const PointCosts& costs, int64_t point_budget_bytes) {
  options.Check();
  if (costs.full_point_bytes <= 0 || costs.image_ref_bytes < 0 ||
      costs.compressed_point_bytes <= 0) {
    throw std::invalid_argument("PointCosts must be positive");
  }
  if (point_budget_bytes < 0) {
    ThrowField("point_budget_bytes", point_budget_bytes, "must not be negative");
  }
  if (options.method == CompressionMethod::kKCD &&
      problem.point_descriptor.rows() != problem.NumPoints()) {
    throw std::invalid_argument("method kcd needs point_descriptor (128 bytes per point)");
  }

  const int64_t num_points = problem.NumPoints();
  const std::vector<int32_t> num_images = CountObservingImages(problem);
  const std::vector<uint32_t> rank = SeededRanks(num_points, options.seed);
  CompressionResult result;
  result.point_budget_bytes = point_budget_bytes;

  switch (options.method) {
    case CompressionMethod::kNone:
      SelectAll(problem, num_images, costs, &result);
      break;
    case CompressionMethod::kRandom:
      result.full_budget_bytes = point_budget_bytes;
      SelectRandom(problem, num_images, rank, costs, point_budget_bytes, &result);
      break;
    case CompressionMethod::kKCover:
      result.full_budget_bytes = point_budget_bytes;
      GreedyCoverFull(
          problem,
          WithBudgetCover(ImageCover(problem, options.K), problem, options,
                          BudgetObservations(problem, num_images, costs, point_budget_bytes)),
          num_images, rank, costs, point_budget_bytes, [](int64_t) { return 1.0; }, [](int64_t) {},
          &result);
      break;
    case CompressionMethod::kKCD:
      SelectKCD(problem, options, num_images, rank, costs, point_budget_bytes, &result);
      break;
    case CompressionMethod::kHybrid:
      SelectHybrid(problem, options, num_images, rank, costs, point_budget_bytes, &result);
      break;
  }
  return result;
}

}  // namespace hybridmap
