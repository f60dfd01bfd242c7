// The `percept ba` command and the `bundle_adjustment` stage, run through the
// percept binary as a user would.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "integration/run_util.h"
#include "optim/synthetic_scene.h"
#include "percept/core/colmap_io.h"
#include "percept/optim/bal.h"
#include "test_util.h"

namespace percept::optim {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::RunPercept;

const std::string kShared = PERCEPT_SHARED_DATASETS;

// A small BAL problem: 4 cameras, 40 points, observations with the points
// moved off their true positions.
BalProblem PerturbedBal() {
  BalProblem p;
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 4; ++i) {
    const double a = 0.1 * i;
    p.cameras.push_back(
        {0.0, a, 0.0, 0.3 * i, 0.0, -1.0 + std::cos(a), 600.0, 0.0, 0.0});
  }
  for (int j = 0; j < 40; ++j)
    p.points.emplace_back(2 * u(rng), 2 * u(rng), -10 + u(rng));
  for (int j = 0; j < 40; ++j) {
    for (int i = 0; i < 4; ++i) {
      BalObservation o;
      o.camera = i;
      o.point = j;
      BalProject(p.cameras[i], p.points[j], &o.xy);
      p.observations.push_back(o);
    }
  }
  for (auto& x : p.points)
    x += Eigen::Vector3d(0.05 * u(rng), 0.05 * u(rng), 0.05 * u(rng));
  return p;
}

TEST(BaCommandTest, SolvesAndWritesTheResult) {
  test::TempDir dir("ba_cli");
  const BalProblem p = PerturbedBal();
  ASSERT_TRUE(WriteBalProblem(p, dir.Sub("p.txt")).ok());
  const double before = BalRmsPx(p);
  ASSERT_GT(before, 1.0);
  auto r = RunPercept({"ba", "--bal", dir.Sub("p.txt"), "--out",
                       dir.Sub("out/solved.txt"), "--threads", "1",
                       "--max-iterations", "50", "--loss", "huber"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* s :
       {"4 cameras, 40 points, 160 observations", "cost ", "rms ",
        "iterations ", "time ", "solver      DENSE_SCHUR, 1 thread, loss huber",
        "wrote "}) {
    EXPECT_NE(r.out.find(s), std::string::npos) << s << "\n" << r.out;
  }
  auto solved = ReadBalProblem(dir.Sub("out/solved.txt"));
  ASSERT_TRUE(solved.ok()) << solved.status().message();
  EXPECT_LT(BalRmsPx(*solved), 1e-3);
  EXPECT_EQ(solved->observations.size(), 160u);
}

TEST(BaCommandTest, BadInputExitsWithTwo) {
  test::TempDir dir("ba_cli_bad");
  auto missing = RunPercept({"ba", "--bal", dir.Sub("absent.txt")});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.err.find(dir.Sub("absent.txt") + ": no such file"),
            std::string::npos)
      << missing.err;

  test::Spit(dir.Sub("bad.txt"), "1 1 1\n0 0 1.0 zz\n");
  auto bad = RunPercept({"ba", "--bal", dir.Sub("bad.txt")});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find(
                dir.Sub("bad.txt") +
                ":2: expected a number (y of observation 0 (of 1)), got 'zz'"),
            std::string::npos)
      << bad.err;

  test::Spit(dir.Sub("cut.txt.bz2"), "BZh91AY&SY");
  auto cut = RunPercept({"ba", "--bal", dir.Sub("cut.txt.bz2")});
  EXPECT_EQ(cut.exit_code, 2);
  EXPECT_NE(cut.err.find(dir.Sub("cut.txt.bz2") + ":"), std::string::npos)
      << cut.err;

  EXPECT_EQ(RunPercept({"ba"}).exit_code, 2);  // --bal is required
  EXPECT_EQ(
      RunPercept({"ba", "--bal", dir.Sub("bad.txt"), "--loss", "l2"}).exit_code,
      2);
  EXPECT_EQ(RunPercept({"ba", "--bal", dir.Sub("bad.txt"), "--threads", "-1"})
                .exit_code,
            2);
  EXPECT_EQ(
      RunPercept({"ba", "--bal", dir.Sub("bad.txt"), "--max-iterations", "x"})
          .exit_code,
      2);
  EXPECT_FALSE(fs::exists(dir.Sub("out.txt")));
}

TEST(BundleAdjustmentStageTest, RefinesAnImportedModel) {
  test::TempDir dir("ba_stage");
  test::SceneOptions so;
  so.model = CameraModelId::kSimpleRadial;
  Reconstruction rec = test::MakeScene(so);
  std::mt19937_64 rng(9);
  std::normal_distribution<double> n(0.0, 0.03);
  for (Point3D& p : rec.points3D())
    p.xyz += Eigen::Vector3d(n(rng), n(rng), n(rng));
  ASSERT_TRUE(
      WriteColmapModel(rec, dir.Sub("model"), ColmapFormat::kText).ok());
  std::ofstream(dir.Sub("ba.yaml"))
      << "version: 1\nworkspace: ws\nstages:\n"
      << "  - import_model: {path: model}\n"
      << "  - bundle_adjustment: {loss: soft_l1, loss_scale: 2.0}\n";
  auto r = RunPercept({"run", dir.Sub("ba.yaml"), "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(dir.Sub("ws/report.json"));
  const json report = json::parse(in);
  const json& m = report["stages"][1]["metrics"];
  EXPECT_EQ(report["stages"][1]["id"], "bundle_adjustment");
  EXPECT_EQ(m["images"], 8);
  EXPECT_EQ(m["points"], 150);
  EXPECT_EQ(m["solver"], "DENSE_SCHUR");
  EXPECT_GT(m["initial_rms_px"].get<double>(), 1.0);
  EXPECT_LT(m["final_rms_px"].get<double>(), 1e-6);
  EXPECT_LT(m["final_cost"].get<double>(), m["initial_cost"].get<double>());
  EXPECT_GT(m["iterations"].get<int>(), 0);
  for (const char* k : {"solve_time_s", "threads", "termination"})
    EXPECT_TRUE(m.contains(k)) << k;
  auto out = ReadColmapModel(dir.Sub("ws/bundle_adjustment/model"),
                             ColmapFormat::kBinary);
  ASSERT_TRUE(out.ok()) << out.status().message();
  EXPECT_LT(out->MeanReprojectionError(),
            1e-6);  // the points' error fields were updated

  // A bad parameter is a config error naming the key.
  std::ofstream(dir.Sub("bad.yaml")) << "version: 1\nworkspace: ws2\nstages:\n"
                                     << "  - import_model: {path: model}\n"
                                     << "  - bundle_adjustment: {loss: l2}\n";
  auto bad = RunPercept({"run", dir.Sub("bad.yaml")});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("'loss'"), std::string::npos) << bad.err;
}

TEST(BundleAdjustmentStageTest, ColmapModelOfHerzJesuDoesNotGetWorse) {
  const std::string model = kShared + "/sfm/colmap-models/herz-jesus-p8/bin";
  if (!fs::exists(model)) GTEST_SKIP() << "shared dataset absent: " << model;
  test::TempDir dir("ba_stage_hj");
  std::ofstream(dir.Sub("ba.yaml"))
      << "version: 1\nworkspace: ws\nstages:\n"
      << "  - import_model: {path: " << model << "}\n"
      << "  - bundle_adjustment: {}\n";
  auto r = RunPercept({"run", dir.Sub("ba.yaml"), "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(dir.Sub("ws/report.json"));
  const json m = json::parse(in)["stages"][1]["metrics"];
  EXPECT_EQ(m["images"], 8);
  // COLMAP's model is already adjusted: the RMS may only go down (measured
  // 0.6342 -> 0.6341 px in 4 iterations, 7546 points, 31311 observations).
  EXPECT_EQ(m["points"], 7546);
  EXPECT_LE(m["final_rms_px"].get<double>(),
            m["initial_rms_px"].get<double>() + 1e-9);
  EXPECT_LT(m["final_rms_px"].get<double>(), 0.65);
  EXPECT_GT(m["final_rms_px"].get<double>(), 0.5);
}

}  // namespace
}  // namespace percept::optim
