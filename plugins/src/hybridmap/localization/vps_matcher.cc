// VPS matching; see hybridmap/localization/vps_matcher.h.
#include "hybridmap/localization/vps_matcher.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

#include "hybridmap/retrieval/byte_descriptor_scan.h"

namespace hybridmap {
namespace {

void BuildInvertedFile(const std::vector<int32_t>& words, int64_t num_words, const char* what,
                       std::vector<int64_t>* offsets, std::vector<int32_t>* points) {
  offsets->assign(num_words + 1, 0);
  for (size_t i = 0; i < words.size(); ++i) {
    const int32_t w = words[i];
    if (w < 0 || w >= num_words)
      throw std::invalid_argument(std::string("VPSMatcher: ") + what + " point " +
                                  std::to_string(i) + " has word " + std::to_string(w) +
                                  " outside [0, " + std::to_string(num_words) + ")");
    ++(*offsets)[w + 1];
  }
  for (int64_t w = 0; w < num_words; ++w) (*offsets)[w + 1] += (*offsets)[w];
  points->assign(words.size(), 0);
  std::vector<int64_t> fill(offsets->begin(), offsets->end() - 1);
  for (size_t i = 0; i < words.size(); ++i) (*points)[fill[words[i]]++] = static_cast<int32_t>(i);
}

// Point -> its unique match; a point keeps its closest feature (VPS).
class UniqueMatches {
 public:
  explicit UniqueMatches(std::vector<UniqueMatch>* unique) : unique_(unique) {}
  void Offer(int32_t feature, int32_t point, int64_t d1, int64_t d2) {
    const float distance = static_cast<float>(std::sqrt(static_cast<double>(d1)));
    const float ratio =
        d2 == std::numeric_limits<int64_t>::max()
            ? 1.f
            : (d2 > 0 ? static_cast<float>(std::sqrt(static_cast<double>(d1) / d2)) : 0.f);
    auto it = std::lower_bound(slots_.begin(), slots_.end(), std::make_pair(point, -1));
    if (it != slots_.end() && it->first == point) {
      UniqueMatch& m = (*unique_)[it->second];
      if (distance < m.distance) {
        m.feature = feature;
        m.distance = distance;
        m.ratio = ratio;
      }
      return;
    }
    slots_.insert(it, std::make_pair(point, static_cast<int32_t>(unique_->size())));
    unique_->push_back({feature, point, distance, ratio});
  }

 private:
  std::vector<UniqueMatch>* unique_;
  std::vector<std::pair<int32_t, int32_t>> slots_;  // (point, index into unique_), sorted
};

// N_t as a count of unique matches (max_num_matches <= 0: no limit).
size_t MatchLimit(const VPSOptions& options) {
  return options.max_num_matches > 0 ? static_cast<size_t>(options.max_num_matches)
                                     : std::numeric_limits<size_t>::max();
}

// Whether N_t ended a search that left some of its `num_candidates` features
// (the priority order) unsearched.
bool StoppedAtLimit(const VPSResult& result, size_t limit, size_t num_candidates) {
  return result.unique.size() >= limit &&
         result.num_features_searched < static_cast<int64_t>(num_candidates);
}

}  // namespace

std::vector<int32_t> PriorityOrder(const std::vector<int64_t>& costs) {
  constexpr int64_t kLast = 0xffffffffLL;
  std::vector<int32_t> order;
  std::vector<int64_t> keys;
  order.reserve(costs.size());
  keys.reserve(costs.size());
  int64_t largest = 0;
  for (size_t i = 0; i < costs.size(); ++i) {
    if (costs[i] < 0) continue;
    order.push_back(static_cast<int32_t>(i));
    keys.push_back(std::min(costs[i], kLast));
    if (costs[i] < kLast) largest = std::max(largest, costs[i]);
  }
  // The "search last" costs rank after every other, with one key.
  for (int64_t& k : keys)
    if (k == kLast) k = largest + 1;
  std::vector<int32_t> next_order(order.size());
  std::vector<int64_t> next_keys(keys.size());
  for (int shift = 0; shift < 64 && ((largest + 1) >> shift) > 0; shift += 8) {
    std::array<size_t, 257> start{};
    for (const int64_t k : keys) ++start[((k >> shift) & 0xff) + 1];
    for (int b = 0; b < 256; ++b) start[b + 1] += start[b];
    for (size_t k = 0; k < order.size(); ++k) {
      const size_t to = start[(keys[k] >> shift) & 0xff]++;
      next_order[to] = order[k];
      next_keys[to] = keys[k];
    }
    order.swap(next_order);
    keys.swap(next_keys);
  }
  return order;
}

void VPSOptions::Check() const {
  if (!(ratio_test > 0.0 && ratio_test <= 1.0))
    throw std::invalid_argument("VPSOptions: ratio_test must be in (0, 1], got " +
                                std::to_string(ratio_test));
  if (ratio_test_scope != "global" && ratio_test_scope != "word")
    throw std::invalid_argument("VPSOptions: ratio_test_scope must be 'global' or 'word', got '" +
                                ratio_test_scope + "'");
  if (ratio_test_cell_points < 0)
    throw std::invalid_argument("VPSOptions: ratio_test_cell_points must be >= 0, got " +
                                std::to_string(ratio_test_cell_points));
  if (max_multi_matches_per_feature < 0)
    throw std::invalid_argument("VPSOptions: max_multi_matches_per_feature must be >= 0, got " +
                                std::to_string(max_multi_matches_per_feature));
}

VPSMatcher::VPSMatcher(const DescriptorMatrix& full_descriptors,
                       const std::vector<int32_t>& full_word,
                       const std::vector<int32_t>& compressed_word, int64_t num_words)
    : full_descriptors_(full_descriptors), num_words_(num_words) {
  if (num_words < 1) throw std::invalid_argument("VPSMatcher: num_words must be >= 1");
  if (static_cast<int64_t>(full_word.size()) != full_descriptors.rows())
    throw std::invalid_argument("VPSMatcher: " + std::to_string(full_descriptors.rows()) +
                                " full descriptors but " + std::to_string(full_word.size()) +
                                " words");
  BuildInvertedFile(full_word, num_words, "full", &full_offsets_, &full_points_);
  BuildInvertedFile(compressed_word, num_words, "compressed", &compressed_offsets_,
                    &compressed_points_);
}

int64_t VPSMatcher::NearestTwoInWord(const uint8_t* d, int32_t w, int32_t* best, int64_t* d1,
                                     int64_t* d2) const {
  *best = -1;
  *d1 = std::numeric_limits<int64_t>::max();
  *d2 = std::numeric_limits<int64_t>::max();
  for (int64_t k = full_offsets_[w]; k < full_offsets_[w + 1]; ++k) {
    const int32_t p = full_points_[k];
    const int64_t dist = DescriptorDistanceSquared(d, full_descriptors_.row(p).data());
    if (dist < *d1) {
      *d2 = *d1;
      *d1 = dist;
      *best = p;
    } else if (dist < *d2) {
      *d2 = dist;
    }
  }
  return full_offsets_[w + 1] - full_offsets_[w];
}

bool VPSMatcher::PassesRatioTest(int64_t d1, int64_t d2, const VPSOptions& options) {
  if (d2 == std::numeric_limits<int64_t>::max()) return options.accept_single_candidate;
  const double tau2 = options.ratio_test * options.ratio_test;
  return static_cast<double>(d1) < tau2 * static_cast<double>(d2);
}

int RatioTestCellLevel(int64_t num_full_points, int branching, int num_levels,
                       int min_cell_points) {
  if (min_cell_points <= 0 || branching < 2) return 0;
  int level = 0;
  double nodes = 1.0;
  for (int l = 1; l <= num_levels; ++l) {
    nodes *= branching;
    if (static_cast<double>(num_full_points) / nodes < min_cell_points) break;
    level = l;
  }
  return level;
}

void VPSMatcher::BuildGlobalIndex(const std::vector<int32_t>& word_cell) {
  int32_t num_cells = 1;
  if (!word_cell.empty()) {
    if (static_cast<int64_t>(word_cell.size()) != num_words_)
      throw std::invalid_argument(
          "VPSMatcher::BuildGlobalIndex: " + std::to_string(word_cell.size()) + " word cells for " +
          std::to_string(num_words_) + " words");
    for (const int32_t c : word_cell) {
      if (c < 0) throw std::invalid_argument("VPSMatcher::BuildGlobalIndex: negative word cell");
      num_cells = std::max(num_cells, c + 1);
    }
  }
  word_cell_ = word_cell;
  cell_points_.assign(num_cells, {});
  const int64_t num_full = full_descriptors_.rows();
  for (int64_t w = 0; w < num_words_; ++w) {
    const int32_t c = word_cell.empty() ? 0 : word_cell[w];
    for (int64_t k = full_offsets_[w]; k < full_offsets_[w + 1]; ++k)
      cell_points_[c].push_back(full_points_[k]);
  }
  cells_.clear();
  for (std::vector<int32_t>& points : cell_points_) {
    std::sort(points.begin(), points.end());
    if (static_cast<int64_t>(points.size()) == num_full) {
      cells_.push_back(std::make_shared<const ByteDescriptorScan>(full_descriptors_));
      continue;
    }
    DescriptorMatrix rows(static_cast<int64_t>(points.size()), kDescriptorDim);
    for (size_t i = 0; i < points.size(); ++i)
      rows.row(static_cast<int64_t>(i)) = full_descriptors_.row(points[i]);
    cells_.push_back(std::make_shared<const ByteDescriptorScan>(rows));
  }
  global_built_ = true;
}

void VPSMatcher::NearestTwoGlobal(const uint8_t* const* descriptors, int count, int32_t* best,
                                  int64_t* d1, int64_t* d2, std::vector<int32_t>* scores,
                                  int32_t cell) const {
  if (!global_built_)
    throw std::logic_error("VPSMatcher::NearestTwoGlobal: BuildGlobalIndex() was not called");
  if (count < 0 || count > ByteDescriptorScan::kGroup)
    throw std::invalid_argument("VPSMatcher::NearestTwoGlobal: count must be in [0, 8], got " +
                                std::to_string(count));
  if (cell < 0 || cell >= num_cells())
    throw std::invalid_argument("VPSMatcher::NearestTwoGlobal: cell " + std::to_string(cell) +
                                " outside [0, " + std::to_string(num_cells()) + ")");
  cells_[cell]->NearestTwo(descriptors, count, best, d1, d2, scores);
  const std::vector<int32_t>& points = cell_points_[cell];
  for (int i = 0; i < count; ++i)
    if (best[i] >= 0) best[i] = points[best[i]];
}

VPSResult VPSMatcher::Match(const uint8_t* descriptors, const std::vector<int32_t>& query_words,
                            const VPSOptions& options) const {
  options.Check();
  const int64_t n = static_cast<int64_t>(query_words.size());
  for (int64_t i = 0; i < n; ++i) {
    if (query_words[i] < 0 || query_words[i] >= num_words_)
      throw std::invalid_argument("VPSMatcher::Match: query feature " + std::to_string(i) +
                                  " has word " + std::to_string(query_words[i]) +
                                  " outside the vocabulary");
  }
  VPSResult result = options.ratio_test_scope == "global"
                         ? MatchGlobal(descriptors, query_words, options)
                         : MatchInWords(descriptors, query_words, options);
  AddMultiMatches(query_words, options, &result);
  return result;
}

VPSResult VPSMatcher::MatchInWords(const uint8_t* descriptors,
                                   const std::vector<int32_t>& query_words,
                                   const VPSOptions& options) const {
  VPSResult result;
  const int64_t n = static_cast<int64_t>(query_words.size());
  // Prioritisation: ascending search cost, ties by feature index; features
  // of words without full points are not searched.
  std::vector<int64_t> costs(static_cast<size_t>(n));
  for (int64_t f = 0; f < n; ++f) {
    const int64_t k = NumFullPointsInWord(query_words[f]);
    costs[f] = k > 0 ? k : -1;
  }
  const std::vector<int32_t> order = PriorityOrder(costs);

  const size_t limit = MatchLimit(options);
  UniqueMatches matches(&result.unique);
  for (const int32_t f : order) {
    if (result.unique.size() >= limit) break;
    const int32_t w = query_words[f];
    const uint8_t* d = descriptors + static_cast<int64_t>(f) * kDescriptorDim;
    int32_t best = -1;
    int64_t d1 = 0, d2 = 0;
    result.num_distance_computations += NearestTwoInWord(d, w, &best, &d1, &d2);
    ++result.num_features_searched;
    if (best < 0) continue;
    if (!PassesRatioTest(d1, d2, options)) continue;
    matches.Offer(f, best, d1, d2);
  }
  result.stopped_at_limit = StoppedAtLimit(result, limit, order.size());
  return result;
}

VPSResult VPSMatcher::MatchGlobal(const uint8_t* descriptors,
                                  const std::vector<int32_t>& query_words,
                                  const VPSOptions& options) const {
  if (!global_built_)
    throw std::logic_error("VPSMatcher::Match: ratio_test_scope 'global' needs BuildGlobalIndex()");
  VPSResult result;
  const int64_t n = static_cast<int64_t>(query_words.size());
  // Prioritisation: ascending number of full points in the feature's word
  // (ties by feature index), features of empty words last.
  std::vector<int64_t> costs(static_cast<size_t>(n));
  for (int64_t f = 0; f < n; ++f) {
    const int64_t k = NumFullPointsInWord(query_words[f]);
    costs[f] = k > 0 ? k : (options.search_empty_words ? std::numeric_limits<int64_t>::max() : -1);
  }
  const std::vector<int32_t> order = PriorityOrder(costs);

  const size_t limit = MatchLimit(options);
  UniqueMatches matches(&result.unique);
  constexpr int kGroup = ByteDescriptorScan::kGroup;
  // Features are scanned a chunk at a time, those of one cell together (8
  // share each loaded block of the scan), and decided one at a time in
  // priority order, so N_t stops exactly as in sequence. With cells a chunk
  // is larger, so that a cell gathers several features.
  const size_t chunk = cells_.size() == 1 ? kGroup : 64;
  std::vector<int32_t> scores;
  std::vector<int32_t> best(chunk), slot_cell(chunk), by_cell(chunk);
  std::vector<int64_t> d1(chunk), d2(chunk);
  const uint8_t* group[kGroup];
  int32_t group_best[kGroup];
  int64_t group_d1[kGroup], group_d2[kGroup];
  auto cell_of = [&](int32_t f) { return word_cell_.empty() ? 0 : word_cell_[query_words[f]]; };
  for (size_t begin = 0; begin < order.size() && result.unique.size() < limit; begin += chunk) {
    const size_t count = std::min(chunk, order.size() - begin);
    for (size_t i = 0; i < count; ++i) {
      slot_cell[i] = cell_of(order[begin + i]);
      by_cell[i] = static_cast<int32_t>(i);
    }
    if (cells_.size() > 1)
      std::stable_sort(by_cell.begin(), by_cell.begin() + static_cast<std::ptrdiff_t>(count),
                       [&](int32_t a, int32_t b) { return slot_cell[a] < slot_cell[b]; });
    for (size_t run = 0; run < count;) {
      const int32_t cell = slot_cell[by_cell[run]];
      size_t run_end = run;
      while (run_end < count && slot_cell[by_cell[run_end]] == cell) ++run_end;
      for (size_t g = run; g < run_end; g += kGroup) {
        const int n = static_cast<int>(std::min<size_t>(kGroup, run_end - g));
        for (int i = 0; i < n; ++i)
          group[i] =
              descriptors + static_cast<int64_t>(order[begin + by_cell[g + i]]) * kDescriptorDim;
        NearestTwoGlobal(group, n, group_best, group_d1, group_d2, &scores, cell);
        for (int i = 0; i < n; ++i) {
          best[by_cell[g + i]] = group_best[i];
          d1[by_cell[g + i]] = group_d1[i];
          d2[by_cell[g + i]] = group_d2[i];
        }
      }
      run = run_end;
    }
    for (size_t i = 0; i < count && result.unique.size() < limit; ++i) {
      ++result.num_features_searched;
      result.num_distance_computations += cells_[slot_cell[i]]->size();
      if (best[i] < 0 || !PassesRatioTest(d1[i], d2[i], options)) continue;
      matches.Offer(order[begin + i], best[i], d1[i], d2[i]);
    }
  }
  result.stopped_at_limit = StoppedAtLimit(result, limit, order.size());
  return result;
}

void VPSMatcher::AddMultiMatches(const std::vector<int32_t>& query_words, const VPSOptions& options,
                                 VPSResult* result) const {
  if (!options.multi_matches) return;
  const int64_t n = static_cast<int64_t>(query_words.size());
  const auto searched = [&](int64_t count) {
    return count > 0 && (options.max_multi_matches_per_feature <= 0 ||
                         count <= options.max_multi_matches_per_feature);
  };
  size_t total = 0;
  for (int64_t i = 0; i < n; ++i) {
    const int64_t count = NumCompressedPointsInWord(query_words[i]);
    if (searched(count)) total += static_cast<size_t>(count);
  }
  result->multi.reserve(total);
  for (int64_t i = 0; i < n; ++i) {
    const int32_t w = query_words[i];
    if (!searched(NumCompressedPointsInWord(w))) continue;
    for (int64_t k = compressed_offsets_[w]; k < compressed_offsets_[w + 1]; ++k) {
      result->multi.push_back(
          {static_cast<int32_t>(i), compressed_points_[k], static_cast<int32_t>(k)});
    }
  }
}

}  // namespace hybridmap
