// Similarity alignment, generalized Procrustes + PCA, the regularising
// projection, .pts files and landmark-model files.
#include "percept/recognition2d/shape.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "percept/recognition2d/landmarks.h"

namespace percept::recognition2d {
namespace {

Shape RandomShape(int n, std::mt19937* rng) {
  std::uniform_real_distribution<double> u(-50, 50);
  Shape s(n, 2);
  for (int i = 0; i < n; ++i) s.row(i) << u(*rng), u(*rng);
  return s;
}

TEST(Similarity, AlignmentRecoversAKnownTransform) {
  std::mt19937 rng(1);
  const Shape a = RandomShape(10, &rng);
  Similarity t;
  t.a = 1.7 * std::cos(0.4);
  t.b = 1.7 * std::sin(0.4);
  t.tx = 12;
  t.ty = -3;
  const Similarity est = AlignSimilarity(a, t.Apply(a));
  EXPECT_NEAR(est.a, t.a, 1e-12);
  EXPECT_NEAR(est.b, t.b, 1e-12);
  EXPECT_NEAR(est.tx, t.tx, 1e-10);
  EXPECT_NEAR(est.ty, t.ty, 1e-10);
  const Shape back = est.Inverse().Apply(t.Apply(a));
  EXPECT_LT((back - a).norm(), 1e-9);
  // Rows and weights: the subset decides.
  Shape b = t.Apply(a);
  b.row(9) << 1000, 1000;  // an outlier outside the rows used
  const Similarity sub = AlignSimilarity(a, b, {0, 1, 2, 3, 4, 5, 6, 7, 8});
  EXPECT_NEAR(sub.a, t.a, 1e-12);
  std::vector<double> w(10, 1.0);
  w[9] = 0.0;
  EXPECT_NEAR(AlignSimilarity(a, b, {}, w).b, t.b, 1e-12);
}

// Shapes made from a base and two deformation modes, each posed randomly:
// the model finds the modes, and a shape in their span is fitted exactly,
// from all points or from a subset.
TEST(ShapeModel, ProcrustesPcaAndTheProjection) {
  std::mt19937 rng(2);
  const int n = 12;
  const Shape base = RandomShape(n, &rng);
  Shape m1 = Shape::Zero(n, 2), m2 = Shape::Zero(n, 2);
  for (int i = 0; i < n; ++i) {
    m1(i, 0) = std::sin(i);
    m2(i, 1) = std::cos(2.0 * i);
  }
  std::normal_distribution<double> g(0, 3);
  std::uniform_real_distribution<double> ang(-0.5, 0.5), sc(0.5, 2);
  std::vector<Shape> shapes;
  for (int k = 0; k < 200; ++k) {
    Similarity t;
    const double s = sc(rng), r = ang(rng);
    t.a = s * std::cos(r);
    t.b = s * std::sin(r);
    t.tx = g(rng) * 10;
    t.ty = g(rng) * 10;
    shapes.push_back(t.Apply(Shape(base + g(rng) * m1 + g(rng) * m2)));
  }
  ShapeModelOptions opt;
  opt.variance_kept = 0.999;
  StatusOr<ShapeModel> model = BuildShapeModel(shapes, opt);
  ASSERT_TRUE(model.ok()) << model.status().message();
  // Procrustes leaves (about) two modes; small ones come from the pose
  // normalisation's nonlinearity.
  ASSERT_GE(model->basis.cols(), 2);
  EXPECT_GT(model->variances(1), 20 * model->variances(std::min<Eigen::Index>(2, model->variances.size() - 1)) - 1e-9);
  // A new posed shape of the same family is reproduced to small error.
  Similarity t;
  t.a = 1.3;
  t.b = 0.2;
  t.tx = 5;
  t.ty = 7;
  const Shape target = t.Apply(Shape(base + 2.0 * m1 - 1.5 * m2));
  const ShapeFit all = FitShape(*model, target, {}, {}, 10.0);
  EXPECT_LT((all.shape - target).rowwise().norm().maxCoeff(), 0.2);
  // From half the points, the other half is predicted.
  const ShapeFit half = FitShape(*model, target, {0, 1, 2, 3, 4, 5}, {}, 10.0);
  EXPECT_LT((half.shape - target).rowwise().norm().maxCoeff(), 1.0);
  // Clamping keeps an implausible shape plausible: a wild point moves less
  // than it was displaced.
  Shape wild = target;
  wild.row(3) += Eigen::RowVector2d(80, 0);
  const ShapeFit clamped = FitShape(*model, wild, {}, {}, 3.0);
  EXPECT_LT((clamped.shape.row(3) - target.row(3)).norm(), 40.0);
}

TEST(Pts, ReadsPlainAndIbugFilesWithClearErrors) {
  const std::string dir = ::testing::TempDir();
  const std::string plain = dir + "/plain.pts", ibug = dir + "/ibug.pts", bad = dir + "/bad.pts";
  {
    std::ofstream f(plain);
    f << "1.5 2\n3 4.25\n5 6\n";
  }
  {
    std::ofstream f(ibug);
    f << "version: 1\nn_points: 3\n{\n2.5 3\n4 5.25\n6 7\n}\n";
  }
  StatusOr<Shape> a = ReadPts(plain, 3), b = ReadPts(ibug, 3);
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(b.ok());
  EXPECT_LT((*a - *b).norm(), 1e-12);  // iBUG is 1-based
  {
    std::ofstream f(bad);
    f << "1 2\n3 x\n";
  }
  StatusOr<Shape> c = ReadPts(bad, 2);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find(bad + ":2:1"), std::string::npos) << c.status().message();
  StatusOr<Shape> d = ReadPts(plain, 68);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("expected 68 points, found 3"), std::string::npos);
  ASSERT_TRUE(WritePts(dir + "/out.pts", *a).ok());
  StatusOr<Shape> e = ReadPts(dir + "/out.pts", 3);
  ASSERT_TRUE(e.ok());
  EXPECT_LT((*e - *a).norm(), 1e-4);
}

TEST(LandmarkModelFile, RoundTripsAndRejectsCorruptFiles) {
  std::mt19937 rng(3);
  LandmarkModel m;
  m.shape.mean = RandomShape(5, &rng);
  m.shape.basis = Eigen::MatrixXd::Identity(10, 2);
  m.shape.variances = Eigen::Vector2d(4, 1);
  m.box_offset = {0.1, -0.2};
  LandmarkLevel l;
  l.points = {0, 1, 2, 3, 4};
  l.patch = 3;
  l.scale = 0.5;
  l.radius = {3, 4, 5, 6, 7};
  l.candidates = {2, 2, 3, 3, 4};
  l.templates.assign(5, std::vector<float>(18, 0.25f));
  for (int c = 1; c < 5; ++c) {
    l.edges.push_back({c - 1, c});
    l.offset_mean.emplace_back(c, -c);
    l.offset_inv_cov.push_back(Eigen::Matrix2d::Identity() * c);
  }
  m.levels.push_back(l);
  const std::string path = ::testing::TempDir() + "/lm.json";
  ASSERT_TRUE(WriteLandmarkModel(m, path).ok());
  StatusOr<LandmarkModel> r = ReadLandmarkModel(path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_LT((r->shape.mean - m.shape.mean).norm(), 1e-12);
  EXPECT_EQ(r->levels[0].edges, l.edges);
  EXPECT_EQ(r->levels[0].templates, l.templates);
  EXPECT_EQ(r->levels[0].scale, 0.5);
  EXPECT_EQ(r->levels[0].offset_inv_cov[3], l.offset_inv_cov[3]);
  std::string text;
  {
    std::ifstream f(path);
    text.assign(std::istreambuf_iterator<char>(f), {});
  }
  {
    std::ofstream f(path, std::ios::trunc);
    f << text.substr(0, text.size() - 40);
  }
  r = ReadLandmarkModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("byte"), std::string::npos) << r.status().message();
  // A template of the wrong length is named.
  LandmarkModel broken = m;
  broken.levels[0].templates[2].resize(5);
  ASSERT_TRUE(WriteLandmarkModel(broken, path).ok());
  r = ReadLandmarkModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("levels[0].templates[2]"), std::string::npos) << r.status().message();
}

TEST(LandmarkModelFile, RoundTripsRegressionStagesScoringAndStarts) {
  std::mt19937 rng(4);
  LandmarkModel m;
  m.method = LandmarkMethod::kRegression;
  m.shape.mean = RandomShape(5, &rng);
  m.shape.basis = Eigen::MatrixXd::Identity(10, 2);
  m.shape.variances = Eigen::Vector2d(4, 1);
  RegressionStage st;
  st.cells = 2;
  st.cell = 7;
  st.bins = 4;
  st.ridge = 3;
  st.weights = Eigen::MatrixXf::Random(5 * 2 * 2 * 4, 10);
  st.feature_mean = Eigen::RowVectorXf::Random(5 * 2 * 2 * 4);
  st.bias = Eigen::RowVectorXf::Random(10);
  RegressionStage local = st;  // a local stage: one point's histograms per map
  local.local = true;
  local.weights = Eigen::MatrixXf::Random(2 * 2 * 4, 10);
  local.pull = Eigen::VectorXf::Random(5).cwiseAbs();
  m.regression = {st, st, local};
  m.scoring.points = {0, 1, 2, 3, 4};
  m.scoring.patch = 3;
  m.scoring.use_mrf = false;
  m.scoring.radius.assign(5, 1);
  m.scoring.candidates.assign(5, 1);
  m.scoring.templates.assign(5, std::vector<float>(18, -0.5f));
  m.starts = {RandomShape(5, &rng), RandomShape(5, &rng)};
  const std::string path = ::testing::TempDir() + "/lm_sdm.json";
  ASSERT_TRUE(WriteLandmarkModel(m, path).ok());
  StatusOr<LandmarkModel> r = ReadLandmarkModel(path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->method, LandmarkMethod::kRegression);
  EXPECT_TRUE(r->levels.empty());
  ASSERT_EQ(r->regression.size(), 3u);
  EXPECT_FALSE(r->regression[1].local);
  EXPECT_EQ(r->regression[1].weights, st.weights);  // float32 kept bit for bit
  EXPECT_TRUE(r->regression[2].local);
  EXPECT_EQ(r->regression[2].weights, local.weights);
  EXPECT_EQ(r->regression[2].pull, local.pull);
  EXPECT_EQ(r->regression[1].pull.size(), 0);
  EXPECT_EQ(r->regression[2].feature_mean, st.feature_mean);
  EXPECT_EQ(r->regression[1].feature_mean, st.feature_mean);
  EXPECT_EQ(r->regression[1].bias, st.bias);
  EXPECT_EQ(r->regression[1].cell, 7);
  EXPECT_EQ(r->scoring.templates, m.scoring.templates);
  ASSERT_EQ(r->starts.size(), 2u);
  EXPECT_LT((r->starts[1] - m.starts[1]).norm(), 1e-12);
  // A matrix of the wrong size is refused, naming the stage.
  LandmarkModel broken = m;
  broken.regression[1].weights = Eigen::MatrixXf::Zero(5 * 2 * 2 * 4, 9);
  ASSERT_TRUE(WriteLandmarkModel(broken, path).ok());
  r = ReadLandmarkModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("regression[1]"), std::string::npos) << r.status().message();
  // A local stage with a global stage's rows is refused too.
  broken = m;
  broken.regression[2].weights = st.weights;
  ASSERT_TRUE(WriteLandmarkModel(broken, path).ok());
  r = ReadLandmarkModel(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("regression[2].features: expected 16 (cells^2 x bins, a local stage)"),
            std::string::npos)
      << r.status().message();
  // A pull on a global stage, of the wrong length or outside [0, 1] is refused.
  for (int k = 0; k < 3; ++k) {
    broken = m;
    if (k == 0) broken.regression[0].pull = local.pull;
    if (k == 1) broken.regression[2].pull = Eigen::VectorXf::Constant(4, 0.5f);
    if (k == 2) broken.regression[2].pull(3) = 1.5f;
    ASSERT_TRUE(WriteLandmarkModel(broken, path).ok());
    r = ReadLandmarkModel(path);
    ASSERT_FALSE(r.ok()) << k;
    EXPECT_NE(r.status().message().find(k == 0 ? "regression[0].pull" : "regression[2].pull: expected 5 shares"),
              std::string::npos)
        << r.status().message();
  }
}

TEST(NormalisedMeanError, IsTheMeanErrorOverTheOuterEyeCornerDistance) {
  Shape truth = Shape::Zero(68, 2);
  truth.row(36) << 0, 0;
  truth.row(45) << 50, 0;
  Shape pred = truth;
  pred.col(0).array() += 5.0;  // every point 5 px off
  EXPECT_NEAR(NormalisedMeanError(pred, truth), 0.1, 1e-12);
}

}  // namespace
}  // namespace percept::recognition2d
