// Pose graphs on real data (../shared/datasets/3d/mapping/pose-graphs):
// sphere2500 from its chained odometry against the noise-free graph, and
// GTSAM's pose3example. Skipped, saying so, when the shared datasets are
// absent.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "percept/geometry/similarity.h"
#include "percept/optim/pose_graph.h"

namespace percept::optim {
namespace {

const std::string kGraphs =
    std::string(PERCEPT_SHARED_DATASETS) + "/3d/mapping/pose-graphs";

#define SKIP_WITHOUT(path)                                                    \
  if (!std::filesystem::exists(path)) {                                       \
    GTEST_SKIP() << "shared dataset not found: " << (path)                    \
                 << " (../shared/datasets is not available on this machine)"; \
  }

PoseGraph Read(const std::string& path, const ReadPoseGraphOptions& o = {}) {
  StatusOr<PoseGraph> g = ReadPoseGraph(path, o);
  EXPECT_TRUE(g.ok()) << g.status().ToString();
  return g.ok() ? std::move(g).value() : PoseGraph{};
}

struct Ate {
  double rmse_m = 0, max_m = 0, rotation_rmse_deg = 0;
};

// Position RMSE after a rigid (Umeyama, no scale) alignment of the estimate
// onto the truth; vertices correspond by index.
Ate AbsoluteError(const PoseGraph& estimate, const PoseGraph& truth) {
  std::vector<Eigen::Vector3d> src, dst;
  for (size_t i = 0; i < truth.vertices.size(); ++i) {
    src.push_back(estimate.vertices[i].world_from_node.translation);
    dst.push_back(truth.vertices[i].world_from_node.translation);
  }
  StatusOr<Sim3> s = geometry::EstimateSim3(src, dst, /*estimate_scale=*/false);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  Ate ate;
  if (!s.ok()) return ate;
  double sum = 0, rot = 0;
  for (size_t i = 0; i < src.size(); ++i) {
    const double e = (dst[i] - *s * src[i]).norm();
    sum += e * e;
    ate.max_m = std::max(ate.max_m, e);
    const double a =
        (s->rotation * estimate.vertices[i].world_from_node.rotation)
            .angularDistance(truth.vertices[i].world_from_node.rotation) *
        180 / M_PI;
    rot += a * a;
  }
  ate.rmse_m = std::sqrt(sum / src.size());
  ate.rotation_rmse_deg = std::sqrt(rot / src.size());
  return ate;
}

TEST(PoseGraphData, Sphere2500GroundTruthChainSatisfiesItsLoopClosures) {
  const std::string path = kGraphs + "/sphere2500_groundtruth.txt";
  SKIP_WITHOUT(path);
  const PoseGraph truth = Read(path);
  ASSERT_EQ(truth.vertices.size(), 2500u);
  ASSERT_EQ(truth.edges.size(), 4949u);
  // The vertices come from chaining the 2499 odometry edges; the 2450 loop
  // closures then hold up to the print rounding of the file (the README
  // measured 2.3e-4 m / 2.5e-4 deg at most): a check of the EDGE3 rotation
  // convention and of the chaining on real data.
  size_t loops = 0;
  double worst_t = 0, worst_r = 0;
  for (const PoseGraphEdge& e : truth.edges) {
    if (!e.loop_closure) continue;
    ++loops;
    const Rigid3& a = truth.vertices[*truth.FindVertex(e.from)].world_from_node;
    const Rigid3& b = truth.vertices[*truth.FindVertex(e.to)].world_from_node;
    const Rigid3 err = e.measurement.Inverse() * (a.Inverse() * b);
    worst_t = std::max(worst_t, err.translation.norm());
    worst_r = std::max(
        worst_r, err.rotation.angularDistance(Eigen::Quaterniond::Identity()));
  }
  std::printf(
      "sphere2500 ground truth: %zu loop closures, worst %.2e m / %.2e deg\n",
      loops, worst_t, worst_r * 180 / M_PI);
  EXPECT_EQ(loops, 2450u);
  EXPECT_LT(worst_t, 1e-3);
  EXPECT_LT(worst_r * 180 / M_PI, 1e-3);
}

TEST(PoseGraphData, Sphere2500OptimisesCloseToGroundTruth) {
  const std::string noisy_path = kGraphs + "/sphere2500.txt";
  const std::string truth_path = kGraphs + "/sphere2500_groundtruth.txt";
  SKIP_WITHOUT(noisy_path);
  SKIP_WITHOUT(truth_path);
  const PoseGraph truth = Read(truth_path);
  PoseGraph graph = Read(noisy_path);  // no vertex lines: chained odometry
  ASSERT_EQ(graph.vertices.size(), 2500u);
  ASSERT_EQ(graph.edges.size(), 4949u);
  const Ate initial = AbsoluteError(graph, truth);

  StatusOr<PoseGraphSummary> s = OptimizePoseGraph(&graph);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  const Ate final_ate = AbsoluteError(graph, truth);
  std::printf(
      "sphere2500 (square-root information, as iSAM): ATE %.3f m -> %.4f m "
      "(max %.4f m, rotation RMSE %.3f deg), cost %.6g -> %.6g, %d iterations, "
      "%.2f s, %s, %d threads, %s\n",
      initial.rmse_m, final_ate.rmse_m, final_ate.max_m,
      final_ate.rotation_rmse_deg, s->initial_cost, s->final_cost,
      s->iterations, s->time_s, s->solver.c_str(), s->num_threads,
      s->termination.c_str());
  EXPECT_TRUE(s->converged) << s->termination;

  // The same noisy edges, started from the ground truth: the least-squares
  // optimum is not the truth (the measurements carry 0.1 m / 0.6-2.3 deg
  // noise per edge), so this gives the ATE the optimum itself has.
  PoseGraph from_truth = graph;
  for (size_t i = 0; i < from_truth.vertices.size(); ++i) {
    from_truth.vertices[i].world_from_node = truth.vertices[i].world_from_node;
  }
  StatusOr<PoseGraphSummary> t = OptimizePoseGraph(&from_truth);
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  const Ate optimum = AbsoluteError(from_truth, truth);
  std::printf(
      "sphere2500 started from the ground truth: ATE %.4f m, cost "
      "%.6g, %d iterations\n",
      optimum.rmse_m, t->final_cost, t->iterations);
  // From the chained odometry (28 m off) the solver reaches the same
  // minimum as from the truth (cost and ATE measured equal: 7402.46 and
  // 0.1796 m, the same from both starts and with tolerances 1e-14).
  EXPECT_GT(initial.rmse_m, 10.0);
  EXPECT_NEAR(s->final_cost, t->final_cost, 1e-4 * t->final_cost);
  EXPECT_NEAR(final_ate.rmse_m, optimum.rmse_m, 0.005);
  // Absolute margin: 0.25 m against the measured 0.18 m (reading the
  // information as plain, not square-root, gives 0.20 m; a failed or
  // partial solve stays at metres).
  EXPECT_LT(final_ate.rmse_m, 0.25);
  // 2 * cost is chi-square with 6 * 4949 - 6 * 2499 = 14700 degrees of
  // freedom (sd 171) when the noise matches the information.
  const double chi2 = 2 * s->final_cost;
  std::printf("sphere2500: chi2 %.0f for 14700 degrees of freedom\n", chi2);
  EXPECT_GT(chi2, 14700 - 6 * 171.0);
  EXPECT_LT(chi2, 14700 + 6 * 171.0);
}

TEST(PoseGraphData, Sphere2500WithSwitchableConstraintsRejectsAlmostNothing) {
  const std::string noisy_path = kGraphs + "/sphere2500.txt";
  const std::string truth_path = kGraphs + "/sphere2500_groundtruth.txt";
  SKIP_WITHOUT(noisy_path);
  SKIP_WITHOUT(truth_path);
  const PoseGraph truth = Read(truth_path);
  PoseGraph graph = Read(noisy_path);
  PoseGraphOptions options;
  options.loop_closure_robustness = LoopClosureRobustness::kSwitchable;
  StatusOr<PoseGraphSummary> s = OptimizePoseGraph(&graph, options);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  const Ate ate = AbsoluteError(graph, truth);
  double min_switch = 1;
  for (const LoopClosureReport& r : s->loop_closures) {
    min_switch = std::min(min_switch, r.weight);
  }
  std::printf(
      "sphere2500 switchable: ATE %.4f m, %zu of %zu loop closures "
      "rejected, smallest switch %.3f, %d iterations, %.2f s\n",
      ate.rmse_m, s->num_rejected, s->loop_closures.size(), min_switch,
      s->iterations, s->time_s);
  // All 2450 loop closures are correct (Gaussian noise only): with the
  // default prior (reject beyond 5 sigma) measured 5 rejected, smallest
  // switch 0.44, ATE 0.186 m against 0.180 m without switches. Margins: at
  // most 0.5% rejected, ATE below 0.25 m as for the plain solve.
  EXPECT_EQ(s->loop_closures.size(), 2450u);
  EXPECT_LE(s->num_rejected, 12u);
  EXPECT_GT(min_switch, 0.2);
  EXPECT_LT(ate.rmse_m, 0.25);
}

TEST(PoseGraphData, Sphere2500ReadAsPlainInformationIsWorse) {
  // Reading the 21 numbers as the information itself (not its square root)
  // weights rotations 100x too little relative to translations; the
  // estimate is then measurably further from the truth. Documents the
  // finding behind Edge3Information::kSqrtInformation.
  const std::string noisy_path = kGraphs + "/sphere2500.txt";
  const std::string truth_path = kGraphs + "/sphere2500_groundtruth.txt";
  SKIP_WITHOUT(noisy_path);
  SKIP_WITHOUT(truth_path);
  const PoseGraph truth = Read(truth_path);
  PoseGraph sqrt_graph = Read(noisy_path);
  ReadPoseGraphOptions plain;
  plain.edge3_information = Edge3Information::kInformation;
  PoseGraph plain_graph = Read(noisy_path, plain);
  ASSERT_TRUE(OptimizePoseGraph(&sqrt_graph).ok());
  StatusOr<PoseGraphSummary> s = OptimizePoseGraph(&plain_graph);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  const Ate a = AbsoluteError(sqrt_graph, truth);
  const Ate b = AbsoluteError(plain_graph, truth);
  std::printf(
      "sphere2500 ATE: square-root information %.4f m, plain "
      "information %.4f m (%d iterations)\n",
      a.rmse_m, b.rmse_m, s->iterations);
  EXPECT_LT(a.rmse_m, b.rmse_m);
}

TEST(PoseGraphData, Pose3ExampleReadsAndOptimises) {
  const std::string path = kGraphs + "/pose3example.txt";
  SKIP_WITHOUT(path);
  PoseGraph g = Read(path);
  // The file holds 5 vertices and 6 edges (0-1, 1-2, 2-3, 3-4, 1-4, 3-0).
  ASSERT_EQ(g.vertices.size(), 5u);
  ASSERT_EQ(g.edges.size(), 6u);
  size_t loops = 0;
  for (const PoseGraphEdge& e : g.edges) loops += e.loop_closure ? 1 : 0;
  EXPECT_EQ(loops, 2u);
  EXPECT_EQ(g.edges[0].information, Matrix6d(Matrix6d::Identity() * 10000));
  const PoseGraph before = g;
  StatusOr<PoseGraphSummary> s = OptimizePoseGraph(&g);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  std::printf("pose3example: cost %.6g -> %.6g, %d iterations, %s\n",
              s->initial_cost, s->final_cost, s->iterations,
              s->termination.c_str());
  EXPECT_TRUE(s->converged) << s->termination;
  EXPECT_LE(s->final_cost, s->initial_cost);
  // Vertex 0 is the gauge.
  EXPECT_EQ(g.vertices[0].world_from_node.translation,
            before.vertices[0].world_from_node.translation);
  // The example's measurements disagree with each other by decimetres at
  // sigma 1 cm, so the edges cannot all hold (final cost 18340, the same
  // with tolerances 1e-14). Checked instead: the reported cost is the sum of
  // the edges' whitened residuals, and a second solve finds nothing better.
  double cost = 0;
  for (const PoseGraphEdge& e : g.edges) {
    StatusOr<double> r = WhitenedEdgeResidual(g, e);
    ASSERT_TRUE(r.ok());
    cost += 0.5 * *r * *r;
  }
  EXPECT_NEAR(cost, s->final_cost, 1e-9 * s->final_cost);
  StatusOr<PoseGraphSummary> again = OptimizePoseGraph(&g);
  ASSERT_TRUE(again.ok());
  EXPECT_GT(again->final_cost, (1 - 1e-5) * s->final_cost);
}

}  // namespace
}  // namespace percept::optim
