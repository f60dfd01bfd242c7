// Pose graphs on synthetic data: file round trips, bad input, optimisation
// of a noisy loop back to its ground truth, and robustness against one wrong
// loop closure (switchable constraints, Cauchy).
#include "percept/optim/pose_graph.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "test_util.h"

namespace percept::optim {
namespace {

using test::Slurp;
using test::Spit;
using test::TempDir;

Eigen::Quaterniond SmallRotation(const Eigen::Vector3d& v) {
  const double a = v.norm();
  if (a == 0) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(a, v / a));
}

// 50 poses on a closed, tilted loop of radius 5 m (about 0.63 m apart), each
// facing along the path and rolling a little.
std::vector<Rigid3> GroundTruthLoop(int n = 50) {
  std::vector<Rigid3> poses;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    const Eigen::Vector3d p(5 * std::cos(a), 5 * std::sin(a),
                            1.0 * std::sin(2 * a));
    const Eigen::Quaterniond q =
        Eigen::AngleAxisd(a + M_PI / 2, Eigen::Vector3d::UnitZ()) *
        Eigen::AngleAxisd(0.2 * std::sin(3 * a), Eigen::Vector3d::UnitX());
    poses.emplace_back(q.normalized(), p);
  }
  return poses;
}

Matrix6d Information(double sigma_t, double sigma_r) {
  Matrix6d info = Matrix6d::Zero();
  info.diagonal() << Eigen::Vector3d::Constant(1 / (sigma_t * sigma_t)),
      Eigen::Vector3d::Constant(1 / (sigma_r * sigma_r));
  return info;
}

constexpr double kOdoSigmaT = 0.05, kOdoSigmaR = 0.01;
constexpr double kLoopSigmaT = 0.01, kLoopSigmaR = 0.002;

// Noisy odometry i -> i+1 (and 49 -> 0), exact loop closures i -> i+10 for
// every 2nd i; vertices start from the chained odometry.
PoseGraph NoisyLoopGraph(const std::vector<Rigid3>& truth, uint64_t seed = 7) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  const int n = static_cast<int>(truth.size());
  PoseGraph g;
  auto add_edge = [&](int a, int b, const Rigid3& meas, const Matrix6d& info) {
    PoseGraphEdge e;
    e.from = a;
    e.to = b;
    e.measurement = meas;
    e.information = info;
    e.loop_closure = IsLoopClosure(a, b);
    g.edges.push_back(e);
  };
  for (int i = 0; i + 1 < n; ++i) {
    const Rigid3 exact = truth[i].Inverse() * truth[i + 1];
    const Eigen::Vector3d dt(noise(rng), noise(rng), noise(rng));
    const Eigen::Vector3d dr(noise(rng), noise(rng), noise(rng));
    const Rigid3 perturb(SmallRotation(kOdoSigmaR * dr), kOdoSigmaT * dt);
    add_edge(i, i + 1, exact * perturb, Information(kOdoSigmaT, kOdoSigmaR));
  }
  for (int i = 0; i + 10 < n; i += 2) {
    add_edge(i, i + 10, truth[i].Inverse() * truth[i + 10],
             Information(kLoopSigmaT, kLoopSigmaR));
  }
  add_edge(n - 1, 0, truth[n - 1].Inverse() * truth[0],
           Information(kLoopSigmaT, kLoopSigmaR));
  // Initial estimate: chained odometry from the true first pose.
  Rigid3 pose = truth[0];
  for (int i = 0; i < n; ++i) {
    if (i > 0) pose = pose * g.edges[i - 1].measurement;
    pose.rotation.normalize();
    g.vertices.push_back({i, pose, false});
  }
  return g;
}

// Position RMSE against the truth, without alignment (vertex 0 is the
// gauge and sits at the true pose).
double PositionRmse(const PoseGraph& g, const std::vector<Rigid3>& truth) {
  double sum = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    sum += (g.vertices[i].world_from_node.translation - truth[i].translation)
               .squaredNorm();
  }
  return std::sqrt(sum / truth.size());
}

double MaxRotationErrorRad(const PoseGraph& g,
                           const std::vector<Rigid3>& truth) {
  double worst = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    worst =
        std::max(worst, g.vertices[i].world_from_node.rotation.angularDistance(
                            truth[i].rotation));
  }
  return worst;
}

// ----------------------------------------------------------------- files

TEST(PoseGraphIo, WriteReadRoundTripIsExact) {
  const std::vector<Rigid3> truth = GroundTruthLoop();
  PoseGraph g = NoisyLoopGraph(truth);
  g.vertices[3].fixed = true;
  g.edges[52].label = "scan 4 <-> scan 14 (ICP)";
  // A full information matrix with off-diagonal terms.
  const Matrix6d a = Matrix6d::Random();
  const Matrix6d m = a * a.transpose() + Matrix6d::Identity();
  g.edges[1].information = 0.5 * (m + m.transpose());
  g.vertices[5].world_from_node.translation.x() = 1.0 / 3.0;

  TempDir dir;
  const std::string path = dir.Sub("graph.g2o");
  ASSERT_TRUE(WritePoseGraph(path, g).ok());
  StatusOr<PoseGraph> back = ReadPoseGraph(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->vertices.size(), g.vertices.size());
  ASSERT_EQ(back->edges.size(), g.edges.size());
  for (size_t i = 0; i < g.vertices.size(); ++i) {
    const PoseGraphVertex &x = g.vertices[i], &y = back->vertices[i];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.fixed, y.fixed) << i;
    EXPECT_EQ(x.world_from_node.translation, y.world_from_node.translation)
        << i;
    EXPECT_EQ(x.world_from_node.rotation.coeffs(),
              y.world_from_node.rotation.coeffs())
        << i;
  }
  for (size_t k = 0; k < g.edges.size(); ++k) {
    const PoseGraphEdge &x = g.edges[k], &y = back->edges[k];
    EXPECT_EQ(x.from, y.from);
    EXPECT_EQ(x.to, y.to);
    EXPECT_EQ(x.loop_closure, y.loop_closure) << k;
    EXPECT_EQ(x.label, y.label) << k;
    EXPECT_EQ(x.measurement.translation, y.measurement.translation) << k;
    EXPECT_EQ(x.measurement.rotation.coeffs(), y.measurement.rotation.coeffs())
        << k;
    EXPECT_EQ(x.information, y.information) << k;
  }
  // Writing what was read gives the same bytes.
  const std::string again = dir.Sub("again.g2o");
  ASSERT_TRUE(WritePoseGraph(again, *back).ok());
  EXPECT_EQ(Slurp(path), Slurp(again));
  EXPECT_NE(Slurp(path).find("FIX 3\n"), std::string::npos);
}

TEST(PoseGraphIo, ReadsIsamEdge3AndChainsOdometry) {
  TempDir dir;
  const std::string path = dir.Sub("g.txt");
  // 0 -> 1: 1 m along x, yaw 90 deg; 1 -> 2: 1 m along x; 2 -> 0 loop.
  const double h = M_PI / 2;
  const std::string info = " 10 0 0 0 0 0 10 0 0 0 0 10 0 0 0 100 0 0 100 0 25";
  Spit(path, "EDGE3 0 1 1 0 0 0 0 " + std::to_string(h) + info + "\n" +
                 "EDGE3 1 2 1 0 0 0 0 0" + info + "\n" +
                 "EDGE3 2 0 -1 1 0 0 0 " + std::to_string(-h) + info + "\n");
  StatusOr<PoseGraph> g = ReadPoseGraph(path);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  ASSERT_EQ(g->vertices.size(), 3u);
  ASSERT_EQ(g->edges.size(), 3u);
  EXPECT_FALSE(g->edges[0].loop_closure);
  EXPECT_FALSE(g->edges[1].loop_closure);
  EXPECT_TRUE(g->edges[2].loop_closure);
  // Chained: vertex 2 = (1, 0, 0) + R_z(90) (1, 0, 0) = (1, 1, 0).
  EXPECT_LT(
      (g->vertices[2].world_from_node.translation - Eigen::Vector3d(1, 1, 0))
          .norm(),
      1e-6);
  EXPECT_NEAR(
      g->vertices[2].world_from_node.rotation.angularDistance(
          Eigen::Quaterniond(Eigen::AngleAxisd(h, Eigen::Vector3d::UnitZ()))),
      0.0, 1e-6);
  // The 21 numbers are iSAM's square-root information: information = R^T R.
  Eigen::Matrix<double, 6, 1> diag;
  diag << 100, 100, 100, 10000, 10000, 625;
  EXPECT_EQ(g->edges[0].information, Matrix6d(diag.asDiagonal()));
  // Read as plain information instead.
  ReadPoseGraphOptions plain;
  plain.edge3_information = Edge3Information::kInformation;
  StatusOr<PoseGraph> p = ReadPoseGraph(path, plain);
  ASSERT_TRUE(p.ok());
  diag << 10, 10, 10, 100, 100, 25;
  EXPECT_EQ(p->edges[0].information, Matrix6d(diag.asDiagonal()));
  // Roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
  Spit(path, "VERTEX3 0 0 0 0 0 0 0\nVERTEX3 1 1 2 3 0.1 0.2 0.3\n" +
                 std::string("EDGE3 0 1 1 2 3 0.1 0.2 0.3") + info + "\n");
  g = ReadPoseGraph(path);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  const Eigen::Matrix3d expected =
      (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()) *
       Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  EXPECT_LT(
      (g->vertices[1].world_from_node.rotation.toRotationMatrix() - expected)
          .cwiseAbs()
          .maxCoeff(),
      1e-12);
}

// Reads `content` and expects a parse error whose message contains every
// one of `parts`.
void ExpectParseError(const std::string& content,
                      const std::vector<std::string>& parts) {
  TempDir dir;
  const std::string path = dir.Sub("bad.g2o");
  Spit(path, content);
  StatusOr<PoseGraph> g = ReadPoseGraph(path);
  ASSERT_FALSE(g.ok()) << content;
  EXPECT_EQ(g.status().code(), StatusCode::kParseError)
      << g.status().ToString();
  EXPECT_NE(g.status().message().find(path), std::string::npos)
      << g.status().ToString();
  for (const std::string& part : parts) {
    EXPECT_NE(g.status().message().find(part), std::string::npos)
        << "expected '" << part << "' in: " << g.status().ToString();
  }
}

const std::string kV0 = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n";
const std::string kV1 = "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n";
const std::string kInfo = " 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1";

TEST(PoseGraphIo, BadInputNamesFileLineAndColumn) {
  // Line 3, a non-number in field y (column 19).
  ExpectParseError(kV0 + kV1 + "VERTEX_SE3:QUAT 2 1 abc 0 0 0 0 1\n",
                   {":3:21:", "number", "y", "abc"});
  // Non-unit quaternion (norm 2): column of qx.
  ExpectParseError(kV0 + "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 2\n",
                   {":2:25:", "norm", "unit quaternion"});
  // NaN.
  ExpectParseError(kV0 + "VERTEX_SE3:QUAT 1 nan 0 0 0 0 0 1\n",
                   {":2:", "finite", "x"});
  // Too few fields.
  ExpectParseError(kV0 + "VERTEX_SE3:QUAT 1 1 0 0 0 0\n",
                   {":2:", "qz", "end of the line"});
  // Trailing field.
  ExpectParseError(kV0 + "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1 7\n",
                   {":2:", "unexpected field '7'"});
  // Edge to an unknown vertex: the column of the `to` id.
  ExpectParseError(kV0 + kV1 + "EDGE_SE3:QUAT 0 5 1 0 0 0 0 0 1" + kInfo + "\n",
                   {":3:17:", "unknown vertex 5"});
  // Information not positive definite (I11 = -1).
  ExpectParseError(
      kV0 + kV1 + "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 -1" + kInfo.substr(2) + "\n",
      {":3:", "positive definite"});
  // Missing information entries.
  ExpectParseError(kV0 + kV1 + "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0 0\n",
                   {":3:", "I14", "end of the line"});
  // Duplicate vertex, unknown record, self edge, FIX of an unknown vertex.
  ExpectParseError(kV0 + kV0, {":2:", "duplicate vertex id 0"});
  ExpectParseError(kV0 + "VERTEX_SE2 1 0 0 0\n", {":2:1:", "VERTEX_SE2"});
  ExpectParseError(kV0 + "EDGE_SE3:QUAT 0 0 1 0 0 0 0 0 1" + kInfo + "\n",
                   {":2:", "itself"});
  ExpectParseError(kV0 + "FIX 9\n", {":2:5:", "unknown vertex 9"});
  // Empty file, and EDGE3 only with a gap in the ids (nothing to chain).
  ExpectParseError("", {"no pose-graph records"});
  ExpectParseError("# just a comment\n\n", {"no pose-graph records"});
  ExpectParseError("EDGE3 0 1 1 0 0 0 0 0" + kInfo + "\nEDGE3 1 3 1 0 0 0 0 0" +
                       kInfo + "\n",
                   {":2:9:", "vertex 3", "chaining"});
  // Singular square-root information in EDGE3.
  ExpectParseError(
      "EDGE3 0 1 1 0 0 0 0 0 0 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n",
      {":1:", "singular"});
}

TEST(PoseGraphIo, CrlfCommentsLabelsAndFix) {
  TempDir dir;
  const std::string path = dir.Sub("crlf.g2o");
  Spit(path,
       "# a comment\r\n" + std::string("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\r\n") +
           "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\r\n\r\n" +
           "VERTEX_SE3:QUAT 7 1 1 0 0 0 0 1\r\nFIX 0 7\r\n" +
           "# label: odometry 0-1\r\n" + "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1" +
           " 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\r\n" +
           "EDGE_SE3:QUAT 1 7 0 1 0 0 0 0 1" +
           " 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1");  // no final newline
  StatusOr<PoseGraph> g = ReadPoseGraph(path);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  ASSERT_EQ(g->vertices.size(), 3u);
  ASSERT_EQ(g->edges.size(), 2u);
  EXPECT_TRUE(g->vertices[0].fixed);
  EXPECT_FALSE(g->vertices[1].fixed);
  EXPECT_TRUE(g->vertices[2].fixed);
  EXPECT_EQ(g->edges[0].label, "odometry 0-1");
  EXPECT_EQ(g->edges[1].label, "");
  EXPECT_FALSE(g->edges[0].loop_closure);
  EXPECT_TRUE(g->edges[1].loop_closure);
}

TEST(PoseGraphIo, MissingFileIsNotFoundOrIoError) {
  StatusOr<PoseGraph> g = ReadPoseGraph("/nonexistent/percept/graph.g2o");
  ASSERT_FALSE(g.ok());
  EXPECT_NE(g.status().message().find("/nonexistent/percept/graph.g2o"),
            std::string::npos);
}

TEST(PoseGraphIo, WriteRejectsInvalidGraph) {
  PoseGraph g;
  g.vertices.push_back({0, Rigid3(), false});
  PoseGraphEdge e;
  e.from = 0;
  e.to = 1;  // unknown
  g.edges.push_back(e);
  TempDir dir;
  const Status s = WritePoseGraph(dir.Sub("x.g2o"), g);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("unknown vertex 1"), std::string::npos)
      << s.ToString();
}

// ---------------------------------------------------------- optimisation

TEST(PoseGraphOptimize, NoisyLoopConvergesToGroundTruth) {
  const std::vector<Rigid3> truth = GroundTruthLoop();
  PoseGraph g = NoisyLoopGraph(truth);
  const double initial = PositionRmse(g, truth);
  StatusOr<PoseGraphSummary> s = OptimizePoseGraph(&g);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  const double final_rmse = PositionRmse(g, truth);
  const double final_rot = MaxRotationErrorRad(g, truth);
  std::printf(
      "noisy loop: position RMSE %.4f m -> %.4f m, max rotation error "
      "%.5f rad, cost %.4g -> %.4g, %d iterations, %s\n",
      initial, final_rmse, final_rot, s->initial_cost, s->final_cost,
      s->iterations, s->solver.c_str());
  EXPECT_TRUE(s->converged) << s->termination;
  EXPECT_EQ(s->fixed_vertices, std::vector<int64_t>{0});
  EXPECT_EQ(s->num_rejected, 0u);
  EXPECT_EQ(s->loop_closures.size(), 21u);
  EXPECT_LT(s->final_cost, s->initial_cost);
  // The chained odometry drifts by 0.6 m RMSE. The loop closures are exact
  // but relative (i -> i+10), so the least-squares solution keeps part of
  // the odometry noise: measured 0.06 m and 0.025 rad; margins 0.1 m and
  // 0.05 rad (a wrong residual or composition gives metres).
  EXPECT_GT(initial, 0.3);
  EXPECT_LT(final_rmse, 0.1);
  EXPECT_LT(final_rot, 0.05);
  // At the optimum, 2 * cost is chi-square distributed with (residuals -
  // free parameters) = 6 * 70 - 6 * 49 = 126 degrees of freedom (mean 126,
  // sd 16): a check that the information weighting is right. Measured 112.
  const double chi2 = 2 * s->final_cost;
  EXPECT_GT(chi2, 126 - 4 * 16.0);
  EXPECT_LT(chi2, 126 + 4 * 16.0);
  // The exact loop closures hold within 3 standard deviations.
  for (const LoopClosureReport& r : s->loop_closures) {
    EXPECT_LT(r.residual, 3.0) << r.from << " -> " << r.to;
  }
  // Vertex 0 (the gauge) did not move.
  EXPECT_EQ(g.vertices[0].world_from_node.translation, truth[0].translation);
}

TEST(PoseGraphOptimize, ExactGraphStaysAndFixedVerticesDoNotMove) {
  const std::vector<Rigid3> truth = GroundTruthLoop(20);
  PoseGraph g;
  for (int i = 0; i < 20; ++i) g.vertices.push_back({i, truth[i], false});
  for (int i = 0; i < 20; ++i) {
    PoseGraphEdge e;
    e.from = i;
    e.to = (i + 1) % 20;
    e.measurement = truth[i].Inverse() * truth[e.to];
    e.loop_closure = IsLoopClosure(e.from, e.to);
    g.edges.push_back(e);
  }
  // Move every free vertex; fix vertex 7.
  g.vertices[7].fixed = true;
  for (int i = 0; i < 20; ++i) {
    if (i == 7) continue;
    g.vertices[i].world_from_node.translation +=
        Eigen::Vector3d(0.2, -0.1, 0.05);
  }
  StatusOr<PoseGraphSummary> s = OptimizePoseGraph(&g);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->fixed_vertices, std::vector<int64_t>{7});
  EXPECT_EQ(g.vertices[7].world_from_node.translation, truth[7].translation);
  EXPECT_LT(PositionRmse(g, truth), 1e-6);
  EXPECT_LT(s->final_cost, 1e-10);
}

// One grossly wrong loop closure (4 m and 60 degrees off), with the same
// confidence as the good ones.
PoseGraph WithWrongLoopClosure(PoseGraph g, const std::vector<Rigid3>& truth,
                               size_t* bad_edge) {
  PoseGraphEdge e;
  e.from = 5;
  e.to = 30;
  e.measurement = truth[5].Inverse() * truth[30] *
                  Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(
                             M_PI / 3, Eigen::Vector3d(1, 1, 0).normalized())),
                         Eigen::Vector3d(3, -2, 1.5));
  e.information = Information(kLoopSigmaT, kLoopSigmaR);
  e.loop_closure = true;
  *bad_edge = g.edges.size();
  g.edges.push_back(e);
  return g;
}

TEST(PoseGraphOptimize, OneWrongLoopClosureCannotBendTheMap) {
  const std::vector<Rigid3> truth = GroundTruthLoop();
  const PoseGraph clean_graph = NoisyLoopGraph(truth);
  PoseGraph clean = clean_graph;
  ASSERT_TRUE(OptimizePoseGraph(&clean).ok());
  const double clean_rmse = PositionRmse(clean, truth);

  size_t bad = 0;
  const PoseGraph bad_graph = WithWrongLoopClosure(clean_graph, truth, &bad);
  PoseGraph plain = bad_graph;
  StatusOr<PoseGraphSummary> sp = OptimizePoseGraph(&plain);
  ASSERT_TRUE(sp.ok()) << sp.status().ToString();
  const double plain_rmse = PositionRmse(plain, truth);

  struct Case {
    LoopClosureRobustness robustness;
    double scale;
  };
  // Switchable constraints with the default prior, and Cauchy with scale 5.
  // (Cauchy with scale 1 also down-weights good loop closures, whose
  // whitened residuals start at up to ~100 from the drifted odometry: it
  // ends at 0.17 m with 14 of 21 good ones rejected. Huber keeps a linear
  // pull and is tested below only for doing better than nothing.)
  for (const Case c : {Case{LoopClosureRobustness::kSwitchable, 1.0},
                       Case{LoopClosureRobustness::kCauchy, 5.0}}) {
    SCOPED_TRACE(LoopClosureRobustnessName(c.robustness));
    PoseGraph robust = bad_graph;
    PoseGraphOptions options;
    options.loop_closure_robustness = c.robustness;
    options.loss_scale = c.scale;
    StatusOr<PoseGraphSummary> s = OptimizePoseGraph(&robust, options);
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    const double robust_rmse = PositionRmse(robust, truth);
    const LoopClosureReport* wrong = nullptr;
    double min_good_weight = 1;
    for (const LoopClosureReport& r : s->loop_closures) {
      if (r.edge == bad) {
        wrong = &r;
      } else {
        min_good_weight = std::min(min_good_weight, r.weight);
      }
    }
    ASSERT_NE(wrong, nullptr);
    std::printf(
        "%s: ATE clean %.4f m, wrong loop closure without robustness "
        "%.4f m, with %.4f m; wrong edge weight %.3g residual %.3g, "
        "smallest good weight %.3f, %zu rejected, %d iterations\n",
        LoopClosureRobustnessName(c.robustness), clean_rmse, plain_rmse,
        robust_rmse, wrong->weight, wrong->residual, min_good_weight,
        s->num_rejected, s->iterations);
    EXPECT_TRUE(wrong->rejected);
    EXPECT_EQ(s->num_rejected, 1u);
    EXPECT_LT(wrong->weight, 0.05);
    EXPECT_LE(robust_rmse, 1.1 * clean_rmse);
  }
  // Without robustness the map is clearly bent (measured 2.19 m against
  // 0.06 m clean).
  EXPECT_GT(plain_rmse, 5 * clean_rmse);
  // Huber (scale 1) flags the edge and bends the map much less than plain
  // least squares (measured 0.075 m).
  PoseGraph huber = bad_graph;
  PoseGraphOptions options;
  options.loop_closure_robustness = LoopClosureRobustness::kHuber;
  StatusOr<PoseGraphSummary> sh = OptimizePoseGraph(&huber, options);
  ASSERT_TRUE(sh.ok()) << sh.status().ToString();
  EXPECT_EQ(sh->num_rejected, 1u);
  EXPECT_LT(PositionRmse(huber, truth), 0.2 * plain_rmse);
}

TEST(PoseGraphOptimize, DisconnectedGraphIsFailedPrecondition) {
  const std::vector<Rigid3> truth = GroundTruthLoop(6);
  PoseGraph g;
  for (int i = 0; i < 6; ++i) g.vertices.push_back({i, truth[i], false});
  for (int i : {0, 1, 3, 4}) {  // {0,1,2} and {3,4,5}
    PoseGraphEdge e;
    e.from = i;
    e.to = i + 1;
    e.measurement = truth[i].Inverse() * truth[i + 1];
    g.edges.push_back(e);
  }
  const PoseGraph before = g;
  StatusOr<PoseGraphSummary> s = OptimizePoseGraph(&g);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(s.status().message().find("2 connected components"),
            std::string::npos)
      << s.status().ToString();
  EXPECT_NE(s.status().message().find("vertex 3"), std::string::npos)
      << s.status().ToString();
  // Fixing a vertex in the second component anchors it.
  g.vertices[4].fixed = true;
  s = OptimizePoseGraph(&g);
  EXPECT_FALSE(s.ok());  // vertex 0 is no longer the gauge: first is unanchored
  g.vertices[0].fixed = true;
  s = OptimizePoseGraph(&g);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->fixed_vertices, (std::vector<int64_t>{0, 4}));
  EXPECT_EQ(before.vertices.size(), g.vertices.size());
}

TEST(PoseGraphOptimize, BadOptionsAndGraphs) {
  const std::vector<Rigid3> truth = GroundTruthLoop(10);
  PoseGraph g = NoisyLoopGraph(truth);
  PoseGraphOptions o;
  o.max_iterations = -1;
  EXPECT_EQ(OptimizePoseGraph(&g, o).status().code(),
            StatusCode::kInvalidArgument);
  o = {};
  o.switch_prior_sigma = 0;
  EXPECT_NE(
      OptimizePoseGraph(&g, o).status().message().find("switch_prior_sigma"),
      std::string::npos);
  o = {};
  o.loss_scale = std::nan("");
  EXPECT_EQ(OptimizePoseGraph(&g, o).status().code(),
            StatusCode::kInvalidArgument);
  // Non-positive-definite information.
  PoseGraph h = g;
  h.edges[2].information(3, 3) = -1;
  StatusOr<PoseGraphSummary> s = OptimizePoseGraph(&h);
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("positive definite"), std::string::npos)
      << s.status().ToString();
  // No edges.
  h = g;
  h.edges.clear();
  EXPECT_EQ(OptimizePoseGraph(&h).status().code(),
            StatusCode::kFailedPrecondition);
  // Names.
  EXPECT_EQ(LoopClosureRobustnessFromName("switchable"),
            LoopClosureRobustness::kSwitchable);
  EXPECT_FALSE(LoopClosureRobustnessFromName("tukey").has_value());
}

TEST(PoseGraphOptimize, CancelledStopsWithCancelled) {
  const std::vector<Rigid3> truth = GroundTruthLoop();
  PoseGraph g = NoisyLoopGraph(truth);
  PoseGraphOptions o;
  o.cancelled = [] { return true; };
  EXPECT_EQ(OptimizePoseGraph(&g, o).status().code(), StatusCode::kCancelled);
}

TEST(PoseGraphOptimize, WhitenedResidualMatchesHandComputation) {
  PoseGraph g;
  g.vertices.push_back({0, Rigid3(), false});
  g.vertices.push_back(
      {1, Rigid3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1.3, 0, 0)),
       false});
  PoseGraphEdge e;
  e.from = 0;
  e.to = 1;
  e.measurement.translation = Eigen::Vector3d(1, 0, 0);
  e.information = Information(0.1, 1.0);  // 0.3 m error / 0.1 m sigma = 3
  StatusOr<double> r = WhitenedEdgeResidual(g, e);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(*r, 3.0, 1e-12);
  // A rotation error of 0.2 rad about z with sigma 0.1 rad: 2 sin(0.1) / 0.1.
  g.vertices[1].world_from_node.translation = Eigen::Vector3d(1, 0, 0);
  e.information = Information(1.0, 0.1);
  e.measurement.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(-0.2, Eigen::Vector3d::UnitZ()));
  r = WhitenedEdgeResidual(g, e);
  ASSERT_TRUE(r.ok());
  // meas^-1 * T_01 = (R_z(0.2), R_z(0.2) (1, 0, 0) - R_z(0.2) (1, 0, 0)):
  // no translation error; the rotation part is 2 sin(0.1) / 0.1.
  EXPECT_NEAR(*r, 2 * std::sin(0.1) / 0.1, 1e-12);
}

}  // namespace
}  // namespace percept::optim
