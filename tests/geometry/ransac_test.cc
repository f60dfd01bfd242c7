#include "percept/geometry/ransac.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>
#include <set>
#include <stdexcept>
#include <vector>

namespace percept::geometry {
namespace {

// A 2D line n . p + c = 0 with |n| = 1.
struct Line2 {
  Eigen::Vector2d normal = Eigen::Vector2d::UnitY();
  double offset = 0.0;
};

// Minimal solver only: no Refit, so the engine must run without LO.
class LineEstimator {
 public:
  using Model = Line2;
  static constexpr int kMinSampleSize = 2;

  explicit LineEstimator(std::vector<Eigen::Vector2d> points)
      : points_(std::move(points)) {}

  size_t NumData() const { return points_.size(); }

  std::vector<Line2> Estimate(const std::vector<size_t>& sample) const {
    ++num_estimates;
    const Eigen::Vector2d& p = points_[sample[0]];
    const Eigen::Vector2d d = points_[sample[1]] - p;
    if (d.norm() < 1e-12) return {};
    Line2 line;
    line.normal = Eigen::Vector2d(-d.y(), d.x()).normalized();
    line.offset = -line.normal.dot(p);
    return {line};
  }

  void SquaredResiduals(const Line2& line, std::vector<double>* out) const {
    out->resize(points_.size());
    for (size_t i = 0; i < points_.size(); ++i) {
      const double r = line.normal.dot(points_[i]) + line.offset;
      (*out)[i] = r * r;
    }
  }

  mutable int num_estimates = 0;

 protected:
  std::vector<Eigen::Vector2d> points_;
};

// Adds a total-least-squares refit for local optimisation.
class RefitLineEstimator : public LineEstimator {
 public:
  using LineEstimator::LineEstimator;

  bool Refit(const std::vector<size_t>& inliers, Line2* line) const {
    ++num_refits;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const size_t i : inliers) mean += points_[i];
    mean /= static_cast<double>(inliers.size());
    Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
    for (const size_t i : inliers) {
      const Eigen::Vector2d d = points_[i] - mean;
      scatter += d * d.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(scatter);
    if (eig.info() != Eigen::Success) return false;
    line->normal =
        eig.eigenvectors().col(0).normalized();  // smallest eigenvalue
    line->offset = -line->normal.dot(mean);
    return true;
  }

  mutable int num_refits = 0;
};

static_assert(!EstimatorHasRefit<LineEstimator>::value);
static_assert(EstimatorHasRefit<RefitLineEstimator>::value);

struct LineData {
  std::vector<Eigen::Vector2d> points;
  std::vector<bool> is_inlier;
};

// Points on y = 0.5 x + 1 with Gaussian noise (sigma 0.01), plus outliers at
// least 0.5 away from the line, shuffled.
LineData MakeLineData(int num_inliers, int num_outliers, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> coord(-10.0, 10.0);
  std::normal_distribution<double> noise(0.0, 0.01);
  const Eigen::Vector2d normal = Eigen::Vector2d(-0.5, 1.0).normalized();
  const double offset = -normal.dot(Eigen::Vector2d(0.0, 1.0));
  LineData data;
  for (int i = 0; i < num_inliers; ++i) {
    const double x = coord(rng);
    data.points.emplace_back(x, 0.5 * x + 1.0 + noise(rng));
    data.is_inlier.push_back(true);
  }
  for (int i = 0; i < num_outliers; ++i) {
    Eigen::Vector2d p;
    do {
      p = Eigen::Vector2d(coord(rng), coord(rng));
    } while (std::abs(normal.dot(p) + offset) < 0.5);
    data.points.push_back(p);
    data.is_inlier.push_back(false);
  }
  std::vector<size_t> order(data.points.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  LineData shuffled;
  for (const size_t i : order) {
    shuffled.points.push_back(data.points[i]);
    shuffled.is_inlier.push_back(data.is_inlier[i]);
  }
  return shuffled;
}

RansacOptions LineOptions() {
  RansacOptions options;
  options.max_error = 0.05;  // 5 sigma
  return options;
}

TEST(RansacOptionsTest, DefaultsNeedOnlyAThreshold) {
  RansacOptions options;
  EXPECT_FALSE(options.Check().ok());  // max_error has no sensible default
  options.max_error = 1.0;
  EXPECT_TRUE(options.Check().ok()) << options.Check().message();
}

TEST(RansacOptionsTest, CheckNamesTheBadField) {
  struct Case {
    void (*mutate)(RansacOptions*);
    const char* field;
  };
  const Case cases[] = {
      {[](RansacOptions* o) { o->max_error = 0.0; }, "max_error"},
      {[](RansacOptions* o) { o->max_error = -1.0; }, "max_error"},
      {[](RansacOptions* o) { o->max_error = std::nan(""); }, "max_error"},
      {[](RansacOptions* o) { o->max_error = INFINITY; }, "max_error"},
      {[](RansacOptions* o) { o->confidence = 0.0; }, "confidence"},
      {[](RansacOptions* o) { o->confidence = 1.5; }, "confidence"},
      {[](RansacOptions* o) { o->min_iterations = -1; }, "min_iterations"},
      {[](RansacOptions* o) { o->max_iterations = 0; }, "max_iterations"},
      {[](RansacOptions* o) {
         o->min_iterations = 20;
         o->max_iterations = 10;
       },
       "min_iterations"},
      {[](RansacOptions* o) { o->lo_iterations = -1; }, "lo_iterations"},
  };
  for (const Case& c : cases) {
    RansacOptions options = LineOptions();
    c.mutate(&options);
    const Status status = options.Check();
    ASSERT_FALSE(status.ok()) << c.field;
    EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(status.message().find(c.field), std::string::npos)
        << status.message();
  }
  RansacOptions confidence_one = LineOptions();
  confidence_one.confidence = 1.0;
  EXPECT_TRUE(confidence_one.Check().ok());
}

TEST(RansacTest, InvalidOptionsThrow) {
  const LineData data = MakeLineData(20, 0, 1);
  RansacOptions options;  // max_error = 0
  EXPECT_THROW(RunRansac(LineEstimator(data.points), options),
               std::invalid_argument);
}

TEST(RansacRequiredTrialsTest, FormulaAndGuards) {
  // All inliers: one trial suffices; no inliers / fewer than the sample: cap.
  EXPECT_EQ(RansacRequiredTrials(100, 100, 3, 0.999, 1000), 1u);
  EXPECT_EQ(RansacRequiredTrials(0, 100, 3, 0.999, 1000), 1000u);
  EXPECT_EQ(RansacRequiredTrials(2, 100, 3, 0.999, 1000), 1000u);
  EXPECT_EQ(RansacRequiredTrials(1, 2, 3, 0.999, 1000), 1000u);
  // Confidence 1 never stops early.
  EXPECT_EQ(RansacRequiredTrials(50, 100, 3, 1.0, 1000), 1000u);
  // Large n: the textbook w^s value, ceil(log(0.001) / log(1 - 0.5^3)) = 52.
  EXPECT_EQ(RansacRequiredTrials(500000, 1000000, 3, 0.999, 100000), 52u);
  // Small n: sampling without replacement makes all-inlier samples rarer:
  // P = 5*4*3 / (10*9*8) = 1/12, ceil(log(0.001) / log(11/12)) = 80.
  EXPECT_EQ(RansacRequiredTrials(5, 10, 3, 0.999, 100000), 80u);
  // Capped.
  EXPECT_EQ(RansacRequiredTrials(5, 10, 3, 0.999, 30), 30u);
  // Tiny P (below double resolution of 1 - P) gives the cap, not a crash.
  EXPECT_EQ(RansacRequiredTrials(1000, 1000000000, 3, 0.999, 777), 777u);
}

TEST(RandomSamplerTest, DistinctInRangeAndReproducible) {
  RandomSampler a(42), b(42);
  a.Initialize(10);
  b.Initialize(10);
  std::vector<size_t> sa, sb;
  std::vector<int> counts(10, 0);
  for (int trial = 0; trial < 2000; ++trial) {
    a.Sample(4, &sa);
    b.Sample(4, &sb);
    ASSERT_EQ(sa, sb);
    ASSERT_EQ(sa.size(), 4u);
    const std::set<size_t> unique(sa.begin(), sa.end());
    ASSERT_EQ(unique.size(), 4u);
    for (const size_t i : sa) {
      ASSERT_LT(i, 10u);
      ++counts[i];
    }
  }
  // Each index is drawn with probability 0.4: 800 of 2000 expected.
  for (const int c : counts) {
    EXPECT_GT(c, 650);
    EXPECT_LT(c, 950);
  }
  // The whole set when the sample size equals the data size.
  a.Sample(10, &sa);
  EXPECT_EQ(std::set<size_t>(sa.begin(), sa.end()).size(), 10u);
}

TEST(RansacTest, AdaptiveTerminationStopsFarBelowMaxIterations) {
  const LineData data = MakeLineData(180, 20, 7);  // 10% outliers
  const RefitLineEstimator estimator(data.points);
  const RansacResult<Line2> result = RunRansac(estimator, LineOptions());
  ASSERT_TRUE(result.report.success);
  // With w = 0.9 and s = 2, about 5 trials are needed at confidence 0.999.
  EXPECT_LT(result.report.num_trials, 50u);
  EXPECT_GE(result.report.num_trials, 1u);
  EXPECT_EQ(result.report.inlier_mask, data.is_inlier);
  EXPECT_EQ(result.report.num_inliers, 180u);
  // The refit line is close to y = 0.5 x + 1.
  const Eigen::Vector2d truth = Eigen::Vector2d(-0.5, 1.0).normalized();
  EXPECT_GT(std::abs(result.model.normal.dot(truth)), 1.0 - 1e-5);
}

TEST(RansacTest, ManyOutliersNeedMoreTrials) {
  const LineData easy = MakeLineData(180, 20, 3);
  const LineData hard = MakeLineData(60, 140, 3);  // 70% outliers
  const RansacResult<Line2> a =
      RunRansac(RefitLineEstimator(easy.points), LineOptions());
  const RansacResult<Line2> b =
      RunRansac(RefitLineEstimator(hard.points), LineOptions());
  ASSERT_TRUE(a.report.success);
  ASSERT_TRUE(b.report.success);
  EXPECT_LT(a.report.num_trials, b.report.num_trials);
  EXPECT_EQ(b.report.inlier_mask, hard.is_inlier);
  // w = 0.3: ceil(log(0.001) / log(1 - 60*59 / (200*199))) = 74 once the
  // best model has all inliers; it can only stop later than that.
  EXPECT_GE(b.report.num_trials, 74u);
  EXPECT_LT(b.report.num_trials, 1000u);
}

TEST(RansacTest, MinAndMaxIterationsAreHonoured) {
  const LineData data = MakeLineData(90, 10, 11);
  RansacOptions options = LineOptions();
  options.min_iterations = 200;
  options.max_iterations = 300;
  EXPECT_EQ(
      RunRansac(RefitLineEstimator(data.points), options).report.num_trials,
      200u);

  const LineData hard = MakeLineData(50, 50, 11);
  options = LineOptions();
  options.max_iterations = 7;  // adaptive rule would want about 25
  const RansacResult<Line2> capped =
      RunRansac(LineEstimator(hard.points), options);
  EXPECT_EQ(capped.report.num_trials, 7u);

  options = LineOptions();
  options.confidence = 1.0;
  options.max_iterations = 123;
  EXPECT_EQ(
      RunRansac(RefitLineEstimator(data.points), options).report.num_trials,
      123u);
}

TEST(RansacTest, LocalOptimizationRefitsAndNeverScoresWorse) {
  const LineData data = MakeLineData(150, 50, 5);
  RansacOptions options = LineOptions();
  options.min_iterations = options.max_iterations =
      40;  // same samples with and without LO

  const RefitLineEstimator with_lo(data.points);
  const RansacResult<Line2> lo = RunRansac(with_lo, options);
  options.local_optimization = false;
  const RefitLineEstimator without_lo(data.points);
  const RansacResult<Line2> plain = RunRansac(without_lo, options);

  ASSERT_TRUE(lo.report.success);
  ASSERT_TRUE(plain.report.success);
  EXPECT_GT(with_lo.num_refits, 0);
  EXPECT_GT(lo.report.num_lo_improvements, 0u);
  EXPECT_EQ(without_lo.num_refits, 0);
  EXPECT_EQ(plain.report.num_lo_improvements, 0u);
  EXPECT_EQ(lo.report.num_trials, plain.report.num_trials);
  // A strictly better (least-squares) fit of the same inliers.
  EXPECT_LT(lo.report.score, plain.report.score);
  EXPECT_EQ(lo.report.inlier_mask, data.is_inlier);

  // lo_iterations = 0 disables LO too.
  options.local_optimization = true;
  options.lo_iterations = 0;
  const RefitLineEstimator zero_lo(data.points);
  const RansacResult<Line2> zero = RunRansac(zero_lo, options);
  EXPECT_EQ(zero_lo.num_refits, 0);
  EXPECT_EQ(zero.report.score, plain.report.score);
}

TEST(RansacTest, WorksWithoutRefit) {
  const LineData data = MakeLineData(100, 30, 9);
  const LineEstimator estimator(data.points);
  const RansacResult<Line2> result = RunRansac(estimator, LineOptions());
  ASSERT_TRUE(result.report.success);
  EXPECT_EQ(result.report.num_lo_improvements, 0u);
  EXPECT_GT(estimator.num_estimates, 0);
  // Minimal-sample lines through noisy points may miss a few far inliers but
  // never take an outlier.
  size_t true_positives = 0;
  for (size_t i = 0; i < data.is_inlier.size(); ++i) {
    if (result.report.inlier_mask[i]) {
      EXPECT_TRUE(data.is_inlier[i]) << i;
      ++true_positives;
    }
  }
  EXPECT_GT(true_positives, 90u);
  EXPECT_EQ(result.report.num_inliers, true_positives);
}

TEST(RansacTest, SameSeedSameResult) {
  const LineData data = MakeLineData(60, 60, 13);
  RansacOptions options = LineOptions();
  options.seed = 1234;
  const RansacResult<Line2> a =
      RunRansac(RefitLineEstimator(data.points), options);
  const RansacResult<Line2> b =
      RunRansac(RefitLineEstimator(data.points), options);
  ASSERT_TRUE(a.report.success);
  EXPECT_EQ(a.report.num_trials, b.report.num_trials);
  EXPECT_EQ(a.report.num_inliers, b.report.num_inliers);
  EXPECT_EQ(a.report.score, b.report.score);
  EXPECT_EQ(a.report.inlier_mask, b.report.inlier_mask);
  EXPECT_EQ(a.model.normal, b.model.normal);
  EXPECT_EQ(a.model.offset, b.model.offset);

  // Another seed draws other samples but finds the same inliers.
  options.seed = 99;
  const RansacResult<Line2> c =
      RunRansac(RefitLineEstimator(data.points), options);
  ASSERT_TRUE(c.report.success);
  EXPECT_EQ(c.report.inlier_mask, data.is_inlier);
}

TEST(RansacTest, FailsWithTooFewData) {
  const LineEstimator estimator({Eigen::Vector2d(1.0, 2.0)});
  const RansacResult<Line2> result = RunRansac(estimator, LineOptions());
  EXPECT_FALSE(result.report.success);
  EXPECT_EQ(result.report.num_trials, 0u);
  EXPECT_EQ(result.report.inlier_mask, std::vector<bool>(1, false));
  EXPECT_EQ(estimator.num_estimates, 0);
}

TEST(RansacTest, FailsWhenEverySampleIsDegenerate) {
  // All points coincide: every minimal sample is degenerate.
  const LineEstimator estimator(
      std::vector<Eigen::Vector2d>(10, Eigen::Vector2d(3.0, 4.0)));
  RansacOptions options = LineOptions();
  options.max_iterations = 25;
  const RansacResult<Line2> result = RunRansac(estimator, options);
  EXPECT_FALSE(result.report.success);
  EXPECT_EQ(result.report.num_trials, 25u);
  EXPECT_EQ(result.report.num_inliers, 0u);
  EXPECT_TRUE(std::isinf(result.report.score));
}

// Models exist but none has kMinSampleSize inliers.
struct NoSupportEstimator {
  using Model = int;
  static constexpr int kMinSampleSize = 3;
  size_t NumData() const { return 10; }
  std::vector<int> Estimate(const std::vector<size_t>& sample) const {
    return {static_cast<int>(sample[0])};
  }
  void SquaredResiduals(const int& model, std::vector<double>* out) const {
    out->assign(10, 1e6);
    (*out)[static_cast<size_t>(model)] =
        0.0;  // only the first sampled datum fits
  }
};

TEST(RansacTest, FailsWhenNoModelHasEnoughInliers) {
  RansacOptions options;
  options.max_error = 1.0;
  options.max_iterations = 20;
  const RansacResult<int> result = RunRansac(NoSupportEstimator(), options);
  EXPECT_FALSE(result.report.success);
  EXPECT_EQ(result.report.num_inliers, 1u);
  EXPECT_EQ(result.report.num_trials, 20u);
  EXPECT_DOUBLE_EQ(result.report.score, 9.0);  // nine outliers at the cap 1^2
}

}  // namespace
}  // namespace percept::geometry
