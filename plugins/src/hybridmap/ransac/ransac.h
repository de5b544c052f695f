// Generic RANSAC with pluggable estimator, sampler and support measurer, in
// the style of COLMAP's optim/ransac.h and PoseLib's robust/ransac_impl.h.
//
// Concepts (duck-typed template parameters):
//
//   Estimator
//     using M_t = ...;                        // model type
//     static constexpr int kMinNumSamples;    // minimal sample size n
//     size_t NumData() const;                 // matches scored per hypothesis
//     void Estimate(const std::vector<size_t>& sample, std::vector<M_t>* models) const;
//     void Residuals(const M_t& model, std::vector<double>* squared_residuals) const;
//         // squared reprojection errors in pixels^2, one per datum
//
//   Sampler
//     size_t NumCandidates() const;           // data [0, NumCandidates()) can be sampled
//     bool Sample(size_t sample_size, std::mt19937_64* rng, std::vector<size_t>* sample);
//         // false: the sample was dropped (e.g. a first match without co-visible partners)
//     double AllInlierProbability(const std::vector<char>& inlier_mask, size_t sample_size) const;
//         // probability that one Sample() draws only data of inlier_mask
//
//   SupportMeasurer
//     using Support = ...;
//     Support Evaluate(const std::vector<double>& squared_residuals, double max_squared_residual,
//                      std::vector<char>* inlier_mask) const;
//     bool IsLeftBetter(const Support& left, const Support& right) const;
//     size_t MaxSupport() const;              // |M| in the minimal-inlier-ratio bound
//     // Support has a `num_inliers` member.
//
// Sampling only the first NumCandidates() data while scoring all NumData()
// data is how hypotheses come from the unique matches U while the multi-matches
// W only verify (Camposeco et al., CVPR 2019, Algorithm 1): order the data U
// first, then W.
//
// Termination: the trial bound adapts to the best hypothesis found so far,
//   k = log(1 - confidence) / log(1 - p),
//   p = max(P(a sample is all inliers of the best hypothesis), eps_floor^n),
//   eps_floor = max(min_inlier_ratio, min_num_inliers / MaxSupport()),
// recomputed whenever the best hypothesis improves, and never exceeds
// max_num_trials (the hard cap T of Camposeco et al., Algorithm 1). Dropped
// samples count as trials (Algorithm 1, line 12). The floor
// min_num_inliers / |M| is Sattler et al.'s (TPAMI 2017, Sec. 3, "Improving
// rejection times"): a pose with fewer inliers would not register anyway, so
// RANSAC need only be confident to find one with min_num_inliers. Their
// second floor R (min_inlier_ratio) assumes every registrable query has at
// least that inlier ratio; at R = 0.2 the bound is 373 P3P trials, which
// finds a pose at 10% inliers in about a third of the queries (issue #13),
// so R defaults to 0 here and the bound follows the data: until a hypothesis
// with more than the floor's inliers is found, RANSAC runs the floor's
// (usually T's) trials; once one is found, the bound for its ratio.
// P comes from the sampler (AllInlierProbability): eps^n with eps the best
// hypothesis's inlier ratio among the candidates for uniform sampling
// (hypergeometric, without replacement), and the probability of the guided
// draws for co-visibility sampling, which is far above eps^n when wrong
// matches are spread over the map: with eps^n, RANSAC ran 1,733 trials
// (median) on the 1.9M-point synthetic map at ~10% correct unique matches,
// long after it had found the pose.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace hybridmap {

struct RANSACOptions {
  // Inlier threshold on the reprojection error, in pixels.
  // sqrt(10) px, the threshold of Sattler et al. 2017 (Sec. 6).
  double max_error = 3.1622776601683795;
  // Probability of having drawn at least one all-inlier sample at termination.
  // 0.95 is the value of the k_max bound in Sattler et al. (log(0.05)).
  double confidence = 0.95;
  // R: minimal assumed inlier ratio (Sattler et al. 2017, Sec. 6.1, use 0.2);
  // 0: the bound follows the best hypothesis (floor min_num_inliers / |M|).
  double min_inlier_ratio = 0.0;
  // The 12 in max(R, 12 / |M|): inliers needed to register a query.
  int min_num_inliers = 12;
  // Lower bound on the number of trials.
  int min_num_trials = 0;
  // T: hard cap on the number of trials.
  int max_num_trials = 10000;
  // Seed of the random number generator (deterministic for a fixed seed).
  uint64_t random_seed = 0;

  void Check() const {
    auto fail = [](const std::string& m) { throw std::invalid_argument("RANSACOptions: " + m); };
    if (!(max_error > 0.0)) fail("max_error must be > 0, got " + std::to_string(max_error));
    if (!(confidence > 0.0 && confidence < 1.0))
      fail("confidence must be in (0, 1), got " + std::to_string(confidence));
    if (!(min_inlier_ratio >= 0.0 && min_inlier_ratio <= 1.0))
      fail("min_inlier_ratio must be in [0, 1], got " + std::to_string(min_inlier_ratio));
    if (min_num_inliers < 0)
      fail("min_num_inliers must be >= 0, got " + std::to_string(min_num_inliers));
    if (min_num_trials < 0)
      fail("min_num_trials must be >= 0, got " + std::to_string(min_num_trials));
    if (max_num_trials < 1 || max_num_trials < min_num_trials)
      fail("max_num_trials must be >= max(1, min_num_trials), got " +
           std::to_string(max_num_trials));
  }
};

template <typename Model, typename Support>
struct RANSACReport {
  bool success = false;   // a model with at least kMinNumSamples inliers was found
  size_t num_trials = 0;  // iterations run, dropped samples included
  size_t num_dropped_samples = 0;
  Support support;                // of the best model
  std::vector<char> inlier_mask;  // per datum (Estimator::NumData())
  Model model;
};

// Trials needed to draw an all-inlier sample with probability `confidence`
// when one sample is all inliers with probability `p_good`.
inline size_t RANSACNumTrialsForSampleProbability(double p_good, double confidence,
                                                  size_t max_trials) {
  if (p_good >= 1.0) return 1;
  if (!(p_good > 0.0)) return max_trials;
  const double denom = std::log1p(-p_good);
  if (!(denom < 0.0)) return max_trials;
  const double k = std::ceil(std::log(1.0 - confidence) / denom);
  if (!(k < static_cast<double>(max_trials))) return max_trials;
  return std::max<size_t>(1, static_cast<size_t>(k));
}

// Trials needed to draw an all-inlier sample of size n with probability
// `confidence` when the inlier ratio is `inlier_ratio` (uniform sampling
// with replacement: p = inlier_ratio^n).
inline size_t RANSACNumTrials(double inlier_ratio, int sample_size, double confidence,
                              size_t max_trials) {
  if (inlier_ratio >= 1.0) return 1;
  return RANSACNumTrialsForSampleProbability(std::pow(std::max(0.0, inlier_ratio), sample_size),
                                             confidence, max_trials);
}

template <typename Estimator, typename SupportMeasurer, typename Sampler>
class RANSAC {
 public:
  using Model = typename Estimator::M_t;
  using Support = typename SupportMeasurer::Support;
  using Report = RANSACReport<Model, Support>;

  RANSAC(const RANSACOptions& options, const Estimator& estimator, const SupportMeasurer& measurer,
         Sampler& sampler)
      : options_(options), estimator_(estimator), measurer_(measurer), sampler_(sampler) {
    options_.Check();
  }

  Report Estimate() {
    Report report;
    const size_t num_data = estimator_.NumData();
    const size_t num_candidates = sampler_.NumCandidates();
    report.inlier_mask.assign(num_data, 0);
    if (num_candidates > num_data)
      throw std::invalid_argument("RANSAC: sampler has more candidates than data");
    if (num_candidates < static_cast<size_t>(Estimator::kMinNumSamples)) return report;

    const double max_sq = options_.max_error * options_.max_error;
    const size_t max_trials = static_cast<size_t>(options_.max_num_trials);
    const size_t max_support = std::max<size_t>(1, measurer_.MaxSupport());
    const double ratio_floor = std::min(
        1.0, std::max(options_.min_inlier_ratio, static_cast<double>(options_.min_num_inliers) /
                                                     static_cast<double>(max_support)));
    const double p_floor = std::pow(ratio_floor, Estimator::kMinNumSamples);
    size_t dyn_max_trials =
        RANSACNumTrialsForSampleProbability(p_floor, options_.confidence, max_trials);

    std::mt19937_64 rng(options_.random_seed);
    std::vector<size_t> sample;
    std::vector<Model> models;
    std::vector<double> residuals;
    std::vector<char> mask;
    bool have_best = false;

    for (report.num_trials = 0; report.num_trials < max_trials; ++report.num_trials) {
      if (report.num_trials >= dyn_max_trials &&
          report.num_trials >= static_cast<size_t>(options_.min_num_trials)) {
        break;
      }
      if (!sampler_.Sample(Estimator::kMinNumSamples, &rng, &sample)) {
        ++report.num_dropped_samples;
        continue;
      }
      estimator_.Estimate(sample, &models);
      for (const Model& model : models) {
        estimator_.Residuals(model, &residuals);
        const Support support = measurer_.Evaluate(residuals, max_sq, &mask);
        if (!have_best || measurer_.IsLeftBetter(support, report.support)) {
          have_best = true;
          report.support = support;
          report.model = model;
          report.inlier_mask = mask;
          const double p_all_inliers =
              sampler_.AllInlierProbability(mask, Estimator::kMinNumSamples);
          dyn_max_trials = RANSACNumTrialsForSampleProbability(std::max(p_all_inliers, p_floor),
                                                               options_.confidence, max_trials);
        }
      }
    }
    report.success =
        have_best && report.support.num_inliers >= static_cast<size_t>(Estimator::kMinNumSamples);
    if (!have_best) report.inlier_mask.assign(num_data, 0);
    return report;
  }

 private:
  RANSACOptions options_;
  const Estimator& estimator_;
  const SupportMeasurer& measurer_;
  Sampler& sampler_;
};

}  // namespace hybridmap
