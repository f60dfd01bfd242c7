// The landmark locator's supervised-descent stages (private units of the
// module, tested directly): orientation-histogram features, a stage learned
// on synthetic faces, base64 float arrays in model files, and the iBUG-68
// mirror map.
#include "regression.h"

#include <cmath>
#include <random>
#include <tuple>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "json_file.h"
#include "percept/recognition2d/landmarks.h"

namespace percept::recognition2d {
namespace {

using internal::RegressionSample;

TEST(FloatsInJson, RoundTripAndRejectWrongLengthsAndCharacters) {
  for (size_t n : {0u, 1u, 2u, 3u, 7u}) {
    std::vector<float> v(n);
    for (size_t i = 0; i < n; ++i) v[i] = static_cast<float>(i) * -1.25f + 1e-7f;
    const std::string text = internal::EncodeFloats(v.data(), n);
    EXPECT_EQ(text.size(), (4 * n + 2) / 3 * 4);
    std::vector<float> back(n, 99.f);
    ASSERT_TRUE(internal::DecodeFloats(text, n, back.data())) << n;
    EXPECT_EQ(back, v);
    if (n == 0) continue;
    EXPECT_FALSE(internal::DecodeFloats(text, n + 1, back.data()));  // one float more than the text holds
    std::string bad = text;
    bad[0] = '*';
    EXPECT_FALSE(internal::DecodeFloats(bad, n, back.data()));
  }
  // '=' only pads the last group: 1 float = 4 bytes = "xxxxxx==".
  const float one = 3.5f;
  std::string text = internal::EncodeFloats(&one, 1);
  ASSERT_EQ(text.substr(6), "==");
  float back = 0;
  text[2] = '=';
  EXPECT_FALSE(internal::DecodeFloats(text, 1, &back));
}

TEST(MirrorIbug68, SwapsPartnersAndIsItsOwnInverse) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0, 200);
  Shape s(68, 2);
  for (int i = 0; i < 68; ++i) s.row(i) << u(rng), u(rng);
  const Shape m = MirrorIbug68(s, 256);
  // The subject's right outer eye corner (36) becomes the left one (45).
  EXPECT_DOUBLE_EQ(m(45, 0), 255 - s(36, 0));
  EXPECT_DOUBLE_EQ(m(45, 1), s(36, 1));
  EXPECT_DOUBLE_EQ(m(8, 0), 255 - s(8, 0));  // the chin stays the chin
  EXPECT_DOUBLE_EQ(m(0, 0), 255 - s(16, 0));
  EXPECT_DOUBLE_EQ(m(48, 0), 255 - s(54, 0));
  EXPECT_LT((MirrorIbug68(m, 256) - s).norm(), 1e-12);
}

// A canvas-sized image, a vertical step edge at x = 100: the gradient points
// along +x, orientation bin 0.
TEST(RegressionFeatures, HistogramOfAStepEdgeHoldsOnlyItsOrientation) {
  cv::Mat grey(220, 220, CV_8U, cv::Scalar(20));
  grey.colRange(100, 220).setTo(200);
  RegressionStage stage;
  stage.cells = 3;
  stage.cell = 8;
  stage.bins = 8;
  const internal::OrientationCanvas c = internal::MakeOrientationCanvas(grey, Similarity{}, 220, 1.0, stage.bins);
  Shape pts(1, 2);
  pts << 100, 110;
  std::vector<float> f(static_cast<size_t>(internal::PointFeatureSize(stage)));
  internal::RegressionFeatures(c, stage, pts, f.data());
  double norm = 0, off_bin = 0;
  for (size_t k = 0; k < f.size(); ++k) {
    norm += double(f[k]) * f[k];
    const size_t bin = k % 8;
    if (bin != 0 && bin != 1 && bin != 7) off_bin += std::abs(f[k]);
  }
  EXPECT_NEAR(norm, 1.0, 1e-5);
  EXPECT_LT(off_bin, 1e-4);
  // The middle column of cells sits on the edge: it holds the most.
  const int per_cell = stage.bins;
  auto cell_energy = [&](int cx, int cy) {
    double e = 0;
    for (int b = 0; b < per_cell; ++b) e += f[static_cast<size_t>((cy * 3 + cx) * per_cell + b)];
    return e;
  };
  EXPECT_GT(cell_energy(1, 1), cell_energy(0, 1));
  EXPECT_GT(cell_energy(1, 1), cell_energy(2, 1));
}

// The features by the definition, one pixel at a time: each pixel of the
// patch (cells x cell pixels wide, centred on the point) votes its gradient magnitude, under a Gaussian window of half the
// patch side, into the 2 x 2 nearest cells and the 2 nearest orientation
// bins (bilinearly in each), then SIFT's normalisation (unit length, clipped
// at 0.2, unit length). The module tabulates this; both must agree.
std::vector<double> FeaturesByDefinition(const internal::OrientationCanvas& c, const RegressionStage& s, double u,
                                         double v) {
  std::vector<double> h(static_cast<size_t>(s.cells * s.cells * s.bins), 0.0);
  const double half = 0.5 * s.cells * s.cell;
  for (int y = 0; y < c.magnitude.rows; ++y)
    for (int x = 0; x < c.magnitude.cols; ++x) {
      if (x < std::floor(u - half) || x > std::ceil(u + half) || y < std::floor(v - half) || y > std::ceil(v + half))
        continue;  // the patch: whole pixels from u - half to u + half
      const double cx = (x - u + half) / s.cell - 0.5, cy = (y - v + half) / s.cell - 0.5;
      double o = c.orientation.at<float>(y, x);
      if (o >= s.bins) o -= s.bins;
      const double w = c.magnitude.at<float>(y, x) *
                       std::exp(-((x - u) * (x - u) + (y - v) * (y - v)) / (2 * half * half));
      for (int gy = 0; gy < s.cells; ++gy)
        for (int gx = 0; gx < s.cells; ++gx)
          for (int b = 0; b < s.bins; ++b) {
            const double wx = std::max(0.0, 1 - std::abs(cx - gx)), wy = std::max(0.0, 1 - std::abs(cy - gy));
            double db = std::abs(o - b);
            db = std::min(db, s.bins - db);  // orientation is circular
            const double wo = std::max(0.0, 1 - db);
            h[static_cast<size_t>((gy * s.cells + gx) * s.bins + b)] += w * wx * wy * wo;
          }
    }
  for (int pass = 0; pass < 2; ++pass) {
    double norm = 0;
    for (double e : h) norm += e * e;
    norm = std::sqrt(norm);
    if (norm < 1e-9) break;
    for (double& e : h) e = pass == 0 ? std::min(e / norm, 0.2) : e / norm;
  }
  return h;
}

// Random texture, points inside the canvas, on its border and beyond it, in
// three stage geometries.
TEST(RegressionFeatures, TabulatedVotesEqualVotesByTheDefinition) {
  std::mt19937 rng(7);
  cv::Mat noise(90, 90, CV_8U);
  cv::randu(noise, 0, 256);
  cv::Mat grey;
  cv::GaussianBlur(noise, grey, cv::Size(0, 0), 1.5);
  std::uniform_real_distribution<double> pos(-12.0, 102.0);
  for (const auto& [cells, cell, bins] : {std::tuple{4, 8, 8}, std::tuple{3, 6, 9}, std::tuple{4, 5, 4}}) {
    RegressionStage stage;
    stage.cells = cells;
    stage.cell = cell;
    stage.bins = bins;
    const internal::OrientationCanvas c = internal::MakeOrientationCanvas(grey, Similarity{}, 90, 1.0, bins);
    Shape pts(40, 2);
    for (int i = 0; i < pts.rows(); ++i) pts.row(i) << pos(rng), pos(rng);
    pts.row(0) << 0.0, 0.0;
    pts.row(1) << 89.0, 44.5;
    const int dim = internal::PointFeatureSize(stage);
    std::vector<float> f(static_cast<size_t>(dim * pts.rows()));
    internal::RegressionFeatures(c, stage, pts, f.data());
    for (int i = 0; i < pts.rows(); ++i) {
      const std::vector<double> want = FeaturesByDefinition(c, stage, pts(i, 0), pts(i, 1));
      double err = 0, norm = 0;
      for (int k = 0; k < dim; ++k) {
        err = std::max(err, std::abs(want[static_cast<size_t>(k)] - f[static_cast<size_t>(i * dim + k)]));
        norm += want[static_cast<size_t>(k)] * want[static_cast<size_t>(k)];
      }
      EXPECT_LT(err, 2e-5) << "cells " << cells << " point " << pts.row(i);
      if (std::abs(pts(i, 0) - 45) < 40 && std::abs(pts(i, 1) - 45) < 40) {
        EXPECT_NEAR(norm, 1.0, 1e-9);
      }
    }
  }
}

// Synthetic faces: 10 dark dots at a shape's points (shape noise, then a
// random similarity), drawn on a textured background. Two stages learned from
// perturbed starts must bring held-out faces' starts much closer.
struct SyntheticFace {
  cv::Mat grey;
  Shape truth;
};

SyntheticFace MakeFace(const Shape& mean, std::mt19937* rng) {
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(-1, 1);
  SyntheticFace f;
  f.grey = cv::Mat(256, 256, CV_8U);
  cv::randu(f.grey, 90, 130);
  cv::GaussianBlur(f.grey, f.grey, cv::Size(0, 0), 2.0);
  Shape s = mean;
  for (Eigen::Index i = 0; i < s.rows(); ++i) s.row(i) += Eigen::RowVector2d(n(*rng), n(*rng)) * 2.0;
  Similarity t;
  const double sc = 1.0 + 0.1 * u(*rng), rot = 0.1 * u(*rng);
  t.a = sc * std::cos(rot);
  t.b = sc * std::sin(rot);
  t.tx = 18 + 6 * u(*rng);
  t.ty = 18 + 6 * u(*rng);
  f.truth = t.Apply(s);
  for (Eigen::Index i = 0; i < s.rows(); ++i)
    cv::circle(f.grey, cv::Point2d(f.truth(i, 0), f.truth(i, 1)), 4, cv::Scalar(10 + 15 * (i % 5)), cv::FILLED,
               cv::LINE_AA);
  return f;
}

// A model of 10 points on an ellipse in a 220-pixel canonical frame.
LandmarkModel EllipseModel() {
  LandmarkModel model;
  model.canvas = 220;
  model.smoothing = 1.0;
  model.shape.mean.resize(10, 2);
  for (int i = 0; i < 10; ++i)
    model.shape.mean.row(i) << 110 + 60 * std::cos(0.6 * i + 0.3), 110 + 50 * std::sin(0.6 * i + 0.3);
  return model;
}

TEST(RegressionStage, LearnedStagesBringHeldOutStartsCloser) {
  std::mt19937 rng(11);
  const LandmarkModel model = EllipseModel();
  std::vector<SyntheticFace> faces;
  for (int i = 0; i < 260; ++i) faces.push_back(MakeFace(model.shape.mean, &rng));
  // Starts: the true shape shifted by up to 8 px and scaled by up to 8%.
  std::uniform_real_distribution<double> u(-1, 1);
  auto start = [&](const Shape& truth) {
    const Eigen::RowVector2d c = truth.colwise().mean();
    Shape s = ((truth.rowwise() - c) * (1.0 + 0.08 * u(rng))).rowwise() + c;
    s.rowwise() += Eigen::RowVector2d(8 * u(rng), 8 * u(rng));
    return s;
  };
  std::vector<RegressionSample> train;
  for (int i = 0; i < 200; ++i)
    for (int k = 0; k < 3; ++k) train.push_back({&faces[i].grey, &faces[i].truth, i, start(faces[i].truth)});
  std::vector<RegressionStage> stages(2);
  stages[0].cell = 10;
  stages[1].cell = 6;
  internal::RegressionTraining training;
  training.ridges = {0.01, 0.1, 1.0};
  training.first_validation_face = 170;
  for (RegressionStage& st : stages) ASSERT_TRUE(internal::TrainRegressionStage(model, &st, &train, training, 2).ok());
  EXPECT_EQ(stages[0].weights.rows(), 10 * internal::PointFeatureSize(stages[0]));
  double before = 0, after = 0;
  for (int i = 200; i < 260; ++i) {
    Shape s = start(faces[i].truth);
    before += (s - faces[i].truth).rowwise().norm().mean();
    for (const RegressionStage& st : stages) s = internal::ApplyRegressionStage(model, st, faces[i].grey, s);
    after += (s - faces[i].truth).rowwise().norm().mean();
  }
  before /= 60;
  after /= 60;
  std::printf("held-out mean point error: %.2f px -> %.2f px\n", before, after);
  EXPECT_GT(before, 4.0);
  EXPECT_LT(after, 0.4 * before);
}

// Starts whose points are off the truth each on its own (up to 4 px): a
// local stage, each point's update from its own histograms, brings held-out
// starts closer, and closer than a global stage fitted on the same 150 faces,
// whose 10 x 128 features per output overfit them.
TEST(RegressionStage, LocalStageMovesEachPointByItsOwnHistograms) {
  std::mt19937 rng(17);
  const LandmarkModel model = EllipseModel();
  std::vector<SyntheticFace> faces;
  for (int i = 0; i < 200; ++i) faces.push_back(MakeFace(model.shape.mean, &rng));
  std::uniform_real_distribution<double> u(-4, 4);
  auto start = [&](const Shape& truth) {
    Shape s = truth;
    for (Eigen::Index k = 0; k < s.rows(); ++k) s.row(k) += Eigen::RowVector2d(u(rng), u(rng));
    return s;
  };
  std::vector<RegressionSample> train;
  for (int i = 0; i < 150; ++i)
    for (int k = 0; k < 3; ++k) train.push_back({&faces[i].grey, &faces[i].truth, i, start(faces[i].truth)});
  std::vector<Shape> held_out;
  for (int i = 150; i < 200; ++i) held_out.push_back(start(faces[i].truth));
  internal::RegressionTraining training;
  training.ridges = {0.03, 0.1, 0.3, 1.0};
  training.first_validation_face = 120;
  double before = 0;
  for (int i = 150; i < 200; ++i) before += (held_out[i - 150] - faces[i].truth).rowwise().norm().mean();
  before /= 50;
  double after[2] = {0, 0};
  for (bool local : {false, true}) {
    RegressionStage st;
    st.cells = 4;
    st.cell = 4;
    st.local = local;
    std::vector<RegressionSample> samples = train;
    ASSERT_TRUE(internal::TrainRegressionStage(model, &st, &samples, training, 2).ok());
    const int dim = internal::PointFeatureSize(st);
    EXPECT_EQ(st.weights.rows(), local ? dim : 10 * dim);
    EXPECT_EQ(st.weights.cols(), 20);
    EXPECT_EQ(st.feature_mean.size(), 10 * dim);
    for (int i = 150; i < 200; ++i)
      after[local] += (internal::ApplyRegressionStage(model, st, faces[i].grey, held_out[i - 150]) - faces[i].truth)
                          .rowwise()
                          .norm()
                          .mean();
    after[local] /= 50;
  }
  std::printf("held-out mean point error: start %.2f px, global stage %.2f px, local stage %.2f px\n", before,
              after[0], after[1]);
  // Seeds 1-8: start 3.0-3.1 px, global 0.43-0.47 px, local 0.38-0.41 px.
  EXPECT_LT(after[1], 0.6 * before);
  EXPECT_LT(after[1], after[0]);
}

// The samples' mean point error (current against truth), pixels.
double MeanPointError(const std::vector<RegressionSample>& v) {
  double e = 0;
  for (const RegressionSample& s : v) e += (s.current - *s.truth).rowwise().norm().mean();
  return e / static_cast<double>(v.size());
}

// With folds, a stage is the same, but each training start moves by the stage
// fitted without its face: further from the truth than the stage itself
// moves it, as for a face it never saw.
TEST(RegressionStage, FoldsKeepTheStageAndMoveStartsAsUnseenFaces) {
  std::mt19937 rng(5);
  const LandmarkModel model = EllipseModel();
  std::vector<SyntheticFace> faces;
  for (int i = 0; i < 150; ++i) faces.push_back(MakeFace(model.shape.mean, &rng));
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<RegressionSample> samples;
  for (int i = 0; i < 150; ++i)
    for (int k = 0; k < 4; ++k) {
      Shape s = faces[static_cast<size_t>(i)].truth;
      s.rowwise() += Eigen::RowVector2d(8 * u(rng), 8 * u(rng));
      samples.push_back({&faces[static_cast<size_t>(i)].grey, &faces[static_cast<size_t>(i)].truth, i, s});
    }
  const double start = MeanPointError(samples);
  // 10 x 32 features, fewer than the 600 starts (the primal form), and
  // 10 x 72, more (the dual form).
  for (int cells : {2, 3}) {
    internal::RegressionTraining training;
    training.ridges = {0.1};
    RegressionStage plain, folded;
    plain.cells = folded.cells = cells;
    std::vector<RegressionSample> a = samples, b = samples;
    ASSERT_TRUE(internal::TrainRegressionStage(model, &plain, &a, training, 2).ok());
    training.folds = 5;
    ASSERT_TRUE(internal::TrainRegressionStage(model, &folded, &b, training, 2).ok());
    EXPECT_LT((plain.weights - folded.weights).norm(), 1e-6 * plain.weights.norm());
    const double in_sample = MeanPointError(a), out_of_fold = MeanPointError(b);
    std::printf("%d x %d cells: mean point error: start %.2f px, moved by the stage %.2f px, out of fold %.2f px\n",
                cells, cells, start, in_sample, out_of_fold);
    EXPECT_LT(out_of_fold, start);
    EXPECT_GT(out_of_fold, in_sample * 1.02);
  }
}

// Shapes of 10 points on an ellipse with two modes of their own (the axes'
// ratio, and the lower points drawn in), under a random similarity, plus
// `off` px of noise per point off those modes.
Shape ModalShape(std::mt19937* rng, double off) {
  std::normal_distribution<double> n(0, 1);
  const double a = 60 + 8 * n(*rng), b = 50 - 8 * n(*rng), dent = 6 * n(*rng);
  const double sc = 1.0 + 0.1 * n(*rng), rot = 0.1 * n(*rng);
  Shape s(10, 2);
  for (int i = 0; i < 10; ++i) {
    const double t = 0.6 * i + 0.3;
    s.row(i) << a * std::cos(t), b * std::sin(t) - (std::sin(t) > 0 ? dent * std::sin(t) : 0.0);
  }
  Shape out(10, 2);
  for (int i = 0; i < 10; ++i) {
    out(i, 0) = sc * (std::cos(rot) * s(i, 0) - std::sin(rot) * s(i, 1)) + 128 + off * n(*rng);
    out(i, 1) = sc * (std::sin(rot) * s(i, 0) + std::cos(rot) * s(i, 1)) + 128 + off * n(*rng);
  }
  return out;
}

// The pull to the shape model: starts off their truths point by point
// (2 px) come back towards them when the model holds the truths (a pull near
// all the way, learned on some faces and closer on others too), and are not
// pulled when the truths themselves lie off the model and the starts are
// already close to them.
TEST(ShapePull, LearnedSharePullsIndependentErrorsBackAndLeavesTrueDetail) {
  std::mt19937 rng(3);
  std::vector<Shape> model_shapes;
  for (int i = 0; i < 200; ++i) model_shapes.push_back(ModalShape(&rng, 0.0));
  ShapeModelOptions so;
  so.variance_kept = 0.999;
  StatusOr<ShapeModel> shape = BuildShapeModel(model_shapes, so);
  ASSERT_TRUE(shape.ok());
  ASSERT_GE(shape->basis.cols(), 2);
  LandmarkModel model;
  model.shape = *shape;
  std::normal_distribution<double> n(0, 1);
  auto samples_of = [&](double truth_off, double start_off, std::vector<Shape>* truths) {
    truths->clear();
    for (int i = 0; i < 300; ++i) truths->push_back(ModalShape(&rng, truth_off));
    std::vector<RegressionSample> out;
    for (int i = 0; i < 300; ++i) {
      Shape s = (*truths)[static_cast<size_t>(i)];
      for (Eigen::Index k = 0; k < s.rows(); ++k) s.row(k) += Eigen::RowVector2d(n(rng), n(rng)) * start_off;
      out.push_back({nullptr, &(*truths)[static_cast<size_t>(i)], i, s});
    }
    return out;
  };
  RegressionStage stage;
  stage.local = true;
  std::vector<Shape> truths, other_truths;
  std::vector<RegressionSample> train = samples_of(0.0, 2.0, &truths);
  const double train_before = MeanPointError(train);
  // Its errors are in the truths' canonical frame, whose scale differs.
  const auto [before, after] = internal::LearnShapePull(model, &stage, &train, 2);
  ASSERT_EQ(stage.pull.size(), 10);
  std::printf("truths on the model: mean point error %.2f -> %.2f px, pull %.2f to %.2f\n", before, after,
              stage.pull.minCoeff(), stage.pull.maxCoeff());
  EXPECT_GT(stage.pull.minCoeff(), 0.8f);
  EXPECT_LE(stage.pull.maxCoeff(), 1.0f);
  EXPECT_LT(after, 0.8 * before);
  EXPECT_LT(MeanPointError(train), 0.8 * train_before);  // the samples were pulled
  // Other faces: pulled by the learned shares, closer too.
  std::vector<RegressionSample> test = samples_of(0.0, 2.0, &other_truths);
  const double test_before = MeanPointError(test);
  for (RegressionSample& s : test) s.current = internal::PullToShapeModel(model, stage, s.current);
  EXPECT_LT(MeanPointError(test), 0.8 * test_before);
  // Truths 2 px off the model, starts 0.1 px off the truths: no pull to speak of.
  RegressionStage detail;
  detail.local = true;
  std::vector<RegressionSample> close = samples_of(2.0, 0.1, &truths);
  const auto [close_before, close_after] = internal::LearnShapePull(model, &detail, &close, 2);
  std::printf("truths off the model: mean point error %.3f -> %.3f px, pull %.3f to %.3f\n", close_before,
              close_after, detail.pull.minCoeff(), detail.pull.maxCoeff());
  EXPECT_LT(detail.pull.maxCoeff(), 0.1f);
  EXPECT_LE(close_after, close_before + 1e-9);
  // No pull: the shape itself.
  EXPECT_EQ(internal::PullToShapeModel(model, RegressionStage{}, test[0].current), test[0].current);
}

}  // namespace
}  // namespace percept::recognition2d
