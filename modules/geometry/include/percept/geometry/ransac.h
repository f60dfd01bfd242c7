// A generic RANSAC engine, header-only and templated on the problem: MSAC
// scoring, seeded reproducible sampling, an adaptive stopping rule and
// optional local optimisation (LO-RANSAC).
//
// The problem is described by an Estimator:
//
//   struct MyEstimator {
//     using Model = ...;                     // default-constructible, copyable
//     static constexpr int kMinSampleSize = 3;
//     size_t NumData() const;
//     // All models consistent with a minimal sample (indices into the data);
//     // empty when the sample is degenerate. May return several models.
//     std::vector<Model> Estimate(const std::vector<size_t>& sample) const;
//     // Resizes *out to NumData() and fills it with squared residuals, in the
//     // same units as RansacOptions::max_error squared.
//     void SquaredResiduals(const Model& model, std::vector<double>* out)
//     const;
//     // Optional (detected at compile time): a non-minimal fit on `inliers`
//     // (at least kMinSampleSize of them), starting from *model. Returns false
//     // when no fit is possible; *model may then be left unchanged.
//     bool Refit(const std::vector<size_t>& inliers, Model* model) const;
//   };
//
// Usage:
//
//   RansacOptions options;
//   options.max_error = 0.01;
//   PERCEPT_RETURN_IF_ERROR(options.Check());
//   RansacResult<MyEstimator::Model> r = RunRansac(MyEstimator{...}, options);
//   if (!r.report.success) ...;  // r.model is only meaningful on success
//
// The sampler is a template parameter (RandomSampler by default) so that
// guided samplers (PROSAC, ...) can be plugged in without touching the loop.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "percept/core/status.h"

namespace percept::geometry {

struct RansacOptions {
  // Inlier threshold on the residual (not squared): datum i is an inlier of a
  // model when its squared residual is <= max_error^2. Must be finite and > 0.
  double max_error = 0.0;
  // Wanted probability that at least one all-inlier sample was drawn when the
  // adaptive rule stops. In (0, 1]; 1 disables early stopping.
  double confidence = 0.999;
  // Trials run before the adaptive rule may stop (>= 0, <= max_iterations).
  int min_iterations = 0;
  // Hard cap on the number of trials (minimal samples drawn), >= 1.
  int max_iterations = 10000;
  // Every random choice derives from this seed: same seed, same result.
  uint64_t seed = 0;
  // When a new best model is found, refit it on its inliers (if the estimator
  // has Refit) and keep the refit while the score improves.
  bool local_optimization = true;
  // Maximum refits per new best model (>= 0; 0 disables LO).
  int lo_iterations = 10;

  // InvalidArgument naming the field, its accepted range and the given value.
  Status Check() const;
};

struct RansacReport {
  // A model with at least kMinSampleSize inliers was found.
  bool success = false;
  // Minimal samples drawn.
  size_t num_trials = 0;
  // Inliers of the best model.
  size_t num_inliers = 0;
  // MSAC cost of the best model, sum_i min(r_i^2, max_error^2); lower is
  // better. Infinity when no model was estimated.
  double score = std::numeric_limits<double>::infinity();
  // Per datum: squared residual <= max_error^2 under the best model. Sized
  // NumData() (all false on failure).
  std::vector<bool> inlier_mask;
  // Refits accepted by local optimisation (they lowered the score).
  size_t num_lo_improvements = 0;
};

// What RunRansac returns: the report and the best model (the one whose score
// the report gives). `model` is default-constructed when no model was found.
template <typename Model>
struct RansacResult {
  RansacReport report;
  Model model{};
};

// Number of trials needed so that, with probability `confidence`, at least
// one of them drew an all-inlier sample of `sample_size` distinct data when
// `num_inliers` of `num_data` are inliers:
//
//   N = log(1 - confidence) / log(1 - P),  P = prod_{i<s} (k - i) / (n - i).
//
// P is the exact probability for sampling without replacement; it tends to
// the textbook w^s (w = k / n) for large n and is smaller for small n, where
// w^s would stop too early. Guards: P = 0 (fewer inliers or data than the
// sample size) gives max_trials; confidence >= 1 gives max_trials; otherwise
// P = 1 (all inliers) gives 1. The result is clamped to
// [1, max_trials] (0 only when max_trials is 0).
inline size_t RansacRequiredTrials(size_t num_inliers, size_t num_data,
                                   size_t sample_size, double confidence,
                                   size_t max_trials) {
  if (max_trials == 0) return 0;
  if (num_data < sample_size || num_inliers < sample_size) return max_trials;
  if (!(confidence < 1.0)) return max_trials;
  if (num_inliers >= num_data) return 1;
  double p_all_inliers = 1.0;
  for (size_t i = 0; i < sample_size; ++i) {
    p_all_inliers *= static_cast<double>(num_inliers - i) /
                     static_cast<double>(num_data - i);
  }
  if (p_all_inliers >= 1.0) return 1;
  if (p_all_inliers <= 0.0) return max_trials;
  const double log_fail = std::log1p(-p_all_inliers);  // < 0
  if (!(log_fail < 0.0)) return max_trials;  // P below double resolution
  const double n = std::ceil(std::log1p(-std::max(0.0, confidence)) / log_fail);
  if (!(n < static_cast<double>(max_trials))) return max_trials;
  return std::max<size_t>(1, static_cast<size_t>(n));
}

// Uniform sampling of distinct indices (without replacement) from
// std::mt19937_64. Bounded integers are drawn by rejection instead of
// std::uniform_int_distribution, whose output differs between standard
// libraries, so a seed gives the same samples everywhere.
//
// Sampler concept (for alternatives such as PROSAC): constructible from a
// uint64_t seed; Initialize(num_data) once; Sample(sample_size, &sample)
// per trial, filling `sample` with sample_size distinct indices.
class RandomSampler {
 public:
  explicit RandomSampler(uint64_t seed) : rng_(seed) {}

  void Initialize(size_t num_data) {
    indices_.resize(num_data);
    std::iota(indices_.begin(), indices_.end(), size_t{0});
  }

  // Partial Fisher-Yates shuffle of the persistent index permutation: each
  // position draws uniformly from the not-yet-chosen ones, which gives a
  // uniform sample whatever order earlier calls left behind.
  void Sample(size_t sample_size, std::vector<size_t>* sample) {
    if (sample_size > indices_.size()) {
      throw std::logic_error(
          "RandomSampler: sample size exceeds the number of data");
    }
    sample->resize(sample_size);
    const size_t n = indices_.size();
    for (size_t i = 0; i < sample_size; ++i) {
      const size_t j = i + static_cast<size_t>(UniformBelow(n - i));
      std::swap(indices_[i], indices_[j]);
      (*sample)[i] = indices_[i];
    }
  }

 private:
  // Uniform in [0, bound), bound >= 1.
  uint64_t UniformBelow(uint64_t bound) {
    // 2^64 mod bound: drawing r >= threshold leaves a range whose size is a
    // multiple of bound, so r % bound is unbiased.
    const uint64_t threshold = (uint64_t{0} - bound) % bound;
    while (true) {
      const uint64_t r = rng_();
      if (r >= threshold) return r % bound;
    }
  }

  std::mt19937_64 rng_;
  std::vector<size_t> indices_;
};

// True when Estimator has `bool Refit(const std::vector<size_t>&, Model*)
// const`.
template <typename Estimator, typename = void>
struct EstimatorHasRefit : std::false_type {};
template <typename Estimator>
struct EstimatorHasRefit<
    Estimator, std::void_t<decltype(std::declval<const Estimator&>().Refit(
                   std::declval<const std::vector<size_t>&>(),
                   std::declval<typename Estimator::Model*>()))>>
    : std::is_convertible<decltype(std::declval<const Estimator&>().Refit(
                              std::declval<const std::vector<size_t>&>(),
                              std::declval<typename Estimator::Model*>())),
                          bool> {};

namespace ransac_internal {

// MSAC support of one model. Keeps the residuals of the last evaluated model
// so that the inliers of a just-scored model need no second pass.
template <typename Estimator>
class MsacScorer {
 public:
  using Model = typename Estimator::Model;

  MsacScorer(const Estimator& estimator, double max_error)
      : estimator_(estimator), threshold_sq_(max_error * max_error) {}

  // Returns the MSAC cost; *num_inliers gets the inlier count.
  double Score(const Model& model, size_t* num_inliers) {
    estimator_.SquaredResiduals(model, &residuals_);
    if (residuals_.size() != estimator_.NumData()) {
      throw std::logic_error(
          "RANSAC estimator: SquaredResiduals must output NumData() values");
    }
    double cost = 0.0;
    size_t inliers = 0;
    for (const double r2 : residuals_) {
      if (r2 <= threshold_sq_) {  // false for NaN: an outlier
        cost += r2;
        ++inliers;
      } else {
        cost += threshold_sq_;
      }
    }
    *num_inliers = inliers;
    return cost;
  }

  // Inlier indices of the model last passed to Score().
  void LastInliers(std::vector<size_t>* inliers) const {
    inliers->clear();
    for (size_t i = 0; i < residuals_.size(); ++i) {
      if (residuals_[i] <= threshold_sq_) inliers->push_back(i);
    }
  }

  // Inlier mask of the model last passed to Score().
  std::vector<bool> LastInlierMask() const {
    std::vector<bool> mask(residuals_.size(), false);
    for (size_t i = 0; i < residuals_.size(); ++i)
      mask[i] = residuals_[i] <= threshold_sq_;
    return mask;
  }

 private:
  const Estimator& estimator_;
  double threshold_sq_;
  std::vector<double> residuals_;
};

}  // namespace ransac_internal

// Runs RANSAC on `estimator`. Throws std::invalid_argument when
// options.Check() fails (a programming error: check options from users
// first). Fails (report.success = false) when NumData() < kMinSampleSize or
// no model reaches kMinSampleSize inliers.
//
// Each trial draws a minimal sample, estimates its models and scores them by
// MSAC. A strictly lower score makes a new best model; with local
// optimisation it is then refit on its inliers up to lo_iterations times,
// each refit kept only while it lowers the score. After every new best the
// needed number of trials is recomputed (RansacRequiredTrials); the loop
// stops once at least min_iterations trials ran and the needed number is
// reached, or at max_iterations.
template <typename Estimator, typename Sampler = RandomSampler>
RansacResult<typename Estimator::Model> RunRansac(
    const Estimator& estimator, const RansacOptions& options) {
  using Model = typename Estimator::Model;
  static_assert(Estimator::kMinSampleSize > 0,
                "kMinSampleSize must be positive");
  const Status options_status = options.Check();
  if (!options_status.ok())
    throw std::invalid_argument(options_status.message());

  const size_t num_data = estimator.NumData();
  const size_t sample_size = static_cast<size_t>(Estimator::kMinSampleSize);
  RansacResult<Model> result;
  result.report.inlier_mask.assign(num_data, false);
  if (num_data < sample_size) return result;

  ransac_internal::MsacScorer<Estimator> scorer(estimator, options.max_error);
  Sampler sampler(options.seed);
  sampler.Initialize(num_data);

  const size_t min_trials = static_cast<size_t>(options.min_iterations);
  const size_t max_trials = static_cast<size_t>(options.max_iterations);
  size_t needed_trials = max_trials;
  bool have_best = false;
  Model best{};
  double best_score = std::numeric_limits<double>::infinity();
  size_t best_inliers = 0;
  size_t lo_improvements = 0;

  std::vector<size_t> sample;
  std::vector<size_t> inliers;
  size_t trial = 0;
  while (trial < max_trials && (trial < min_trials || trial < needed_trials)) {
    ++trial;
    sampler.Sample(sample_size, &sample);
    for (const Model& model : estimator.Estimate(sample)) {
      size_t num_inliers = 0;
      const double score = scorer.Score(model, &num_inliers);
      if (!(score < best_score)) continue;
      have_best = true;
      best = model;
      best_score = score;
      best_inliers = num_inliers;

      if constexpr (EstimatorHasRefit<Estimator>::value) {
        if (options.local_optimization) {
          // The scorer holds the residuals of `best` here, and of each
          // accepted refit after it.
          for (int lo = 0; lo < options.lo_iterations; ++lo) {
            scorer.LastInliers(&inliers);
            if (inliers.size() < sample_size) break;
            Model refit = best;
            if (!estimator.Refit(inliers, &refit)) break;
            size_t refit_inliers = 0;
            const double refit_score = scorer.Score(refit, &refit_inliers);
            if (!(refit_score < best_score)) break;
            best = std::move(refit);
            best_score = refit_score;
            best_inliers = refit_inliers;
            ++lo_improvements;
          }
        }
      }
      needed_trials = RansacRequiredTrials(best_inliers, num_data, sample_size,
                                           options.confidence, max_trials);
    }
  }

  RansacReport& report = result.report;
  report.num_trials = trial;
  report.num_lo_improvements = lo_improvements;
  if (!have_best) return result;
  size_t final_inliers = 0;
  report.score = scorer.Score(best, &final_inliers);
  report.num_inliers = final_inliers;
  report.inlier_mask = scorer.LastInlierMask();
  report.success = final_inliers >= sample_size;
  result.model = std::move(best);
  return result;
}

inline Status RansacOptions::Check() const {
  const auto str = [](double v) {
    std::ostringstream s;
    s << v;
    return s.str();
  };
  if (!(std::isfinite(max_error) && max_error > 0.0)) {
    return InvalidArgument(
        "RansacOptions.max_error (the inlier threshold on the residual) must "
        "be a finite "
        "number > 0, got " +
        str(max_error));
  }
  if (!(confidence > 0.0 && confidence <= 1.0)) {
    return InvalidArgument("RansacOptions.confidence must be in (0, 1], got " +
                           str(confidence));
  }
  if (min_iterations < 0) {
    return InvalidArgument("RansacOptions.min_iterations must be >= 0, got " +
                           std::to_string(min_iterations));
  }
  if (max_iterations < 1) {
    return InvalidArgument("RansacOptions.max_iterations must be >= 1, got " +
                           std::to_string(max_iterations));
  }
  if (min_iterations > max_iterations) {
    return InvalidArgument("RansacOptions.min_iterations (" +
                           std::to_string(min_iterations) +
                           ") must not exceed max_iterations (" +
                           std::to_string(max_iterations) + ")");
  }
  if (lo_iterations < 0) {
    return InvalidArgument("RansacOptions.lo_iterations must be >= 0, got " +
                           std::to_string(lo_iterations));
  }
  return Status::Ok();
}

}  // namespace percept::geometry
