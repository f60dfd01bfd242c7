// `percept recognize` through the CLI: PCL's milk carton in its Kinect scene
// (../shared/datasets/3d/recognition; skipped when absent), and bad input.
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "integration/run_util.h"
#include "percept/cloud/registration.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using testing::RunPercept;

const std::string kMilk =
    std::string(PERCEPT_SHARED_DATASETS) + "/3d/recognition/pcl-correspondence-grouping";

std::string FreshDir(const std::string& tag) {
  const std::string dir =
      (fs::path(::testing::TempDir()) / ("reccli_" + tag)).lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(RecognizeCli, MilkCartonDetectionsJsonAndOverlay) {
  if (!fs::exists(kMilk + "/milk.pcd")) GTEST_SKIP() << "shared dataset not found: " << kMilk;
  const std::string out = FreshDir("milk") + "/out";
  const auto r = RunPercept({"recognize", "--scene", kMilk + "/milk_cartoon_all_small_clorox.pcd",
                             "--models", kMilk + "/milk.pcd", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("recognize_3d:"), std::string::npos) << r.out;
  ASSERT_TRUE(fs::exists(out + "/scene_detections.ply"));
  std::ifstream in(out + "/detections.json");
  const nlohmann::json d = nlohmann::json::parse(in);
  ASSERT_GE(d["detections"].size(), 1u);
  const auto& best = d["detections"][0];
  EXPECT_EQ(best["model"], "milk");
  ASSERT_EQ(best["pose"].size(), 16u);
  // The ground truth's translation column (gt_milk_to_scene.txt), within 5 mm
  // at the model's origin plus what 2 degrees move it (the origin is 0.75 m
  // from the carton: README), so within 3 cm.
  auto gt = cloud::ReadTransform(kMilk + "/gt_milk_to_scene.txt");
  ASSERT_TRUE(gt.ok()) << gt.status().ToString();
  for (int row = 0; row < 3; ++row) {
    EXPECT_NEAR(best["pose"][row * 4 + 3].get<double>(), (*gt)(row, 3), 0.03) << "row " << row;
  }
  EXPECT_GT(best["verification"]["supported"].get<int>(), 0);
}

// The global strategy through the CLI: the carton found alone, with the
// view that matched named in detections.json.
TEST(RecognizeCli, MilkCartonByTheGlobalStrategy) {
  if (!fs::exists(kMilk + "/milk.pcd")) GTEST_SKIP() << "shared dataset not found: " << kMilk;
  const std::string out = FreshDir("milk_global") + "/out";
  const auto r = RunPercept({"recognize", "--scene", kMilk + "/milk_cartoon_all_small_clorox.pcd",
                             "--models", kMilk + "/milk.pcd", "--method", "global", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find(" clusters)"), std::string::npos) << r.out;
  std::ifstream in(out + "/detections.json");
  const nlohmann::json d = nlohmann::json::parse(in);
  ASSERT_EQ(d["detections"].size(), 1u) << r.out;
  const auto& best = d["detections"][0];
  EXPECT_EQ(best["model"], "milk");
  EXPECT_GE(best["view"].get<int>(), 0);
  EXPECT_EQ(d["models"][0]["views"].get<int>(), 42);
  auto gt = cloud::ReadTransform(kMilk + "/gt_milk_to_scene.txt");
  ASSERT_TRUE(gt.ok()) << gt.status().ToString();
  for (int row = 0; row < 3; ++row) {
    EXPECT_NEAR(best["pose"][row * 4 + 3].get<double>(), (*gt)(row, 3), 0.03) << "row " << row;
  }
}

TEST(RecognizeCli, Train3dLibraryIsUsedAndCheckedByRecognize) {
  if (!fs::exists(kMilk + "/milk.pcd")) GTEST_SKIP() << "shared dataset not found: " << kMilk;
  const std::string dir = FreshDir("lib");
  auto r = RunPercept({"train-3d", "--models", kMilk + "/milk.pcd", "--out", dir + "/milk.r3d"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("version 1"), std::string::npos) << r.out;
  r = RunPercept({"recognize", "--scene", kMilk + "/milk_cartoon_all_small_clorox.pcd", "--models",
                  dir + "/milk.r3d", "--out", dir + "/out"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/out/detections.json");
  const nlohmann::json d = nlohmann::json::parse(in);
  ASSERT_GE(d["detections"].size(), 1u);
  EXPECT_EQ(d["detections"][0]["model"], "milk");
  // The library holds SHOT descriptors: asking for FPFH is refused.
  r = RunPercept({"recognize", "--scene", kMilk + "/milk_cartoon_all_small_clorox.pcd", "--models",
                  dir + "/milk.r3d", "--descriptor", "fpfh", "--out", dir + "/out2"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("built with other parameters"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/out2/detections.json"));
  // Usage errors.
  r = RunPercept({"train-3d", "--models", dir + "/none", "--out", dir + "/x.r3d"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  r = RunPercept({"train-3d", "--models", kMilk + "/milk.pcd", "--out", dir});
  EXPECT_EQ(r.exit_code, 2) << r.err;
}

TEST(RecognizeCli, AFolderOfModelsOfDifferentSizes) {
  const std::string bunny = std::string(PERCEPT_SHARED_DATASETS) + "/3d/bunny/bun_zipper.ply";
  if (!fs::exists(kMilk + "/milk.pcd") || !fs::exists(bunny)) {
    GTEST_SKIP() << "shared dataset not found: " << kMilk << " or " << bunny;
  }
  // Models of 0.25 m (the carton) and 0.20 m (the bunny) share their
  // lengths; the carton is found, the bunny (absent) is not.
  const std::string dir = FreshDir("folder");
  fs::create_directories(dir + "/models");
  fs::create_symlink(kMilk + "/milk.pcd", dir + "/models/milk.pcd");
  fs::create_symlink(bunny, dir + "/models/bunny.ply");
  const auto r = RunPercept({"recognize", "--scene", kMilk + "/milk_cartoon_all_small_clorox.pcd",
                             "--models", dir + "/models", "--out", dir + "/out"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/out/detections.json");
  const nlohmann::json d = nlohmann::json::parse(in);
  ASSERT_EQ(d["models"].size(), 2u);
  ASSERT_GE(d["detections"].size(), 1u);
  EXPECT_EQ(d["detections"][0]["model"], "milk");
  for (const auto& det : d["detections"]) EXPECT_NE(det["model"], "bunny");
}

TEST(RecognizeCli, BadInputIsAUsageError) {
  const std::string dir = FreshDir("bad");
  {
    std::ofstream f(dir + "/scene.xyz");
    f << "0 0 0\n1 0 0\n0 1 0\n";
  }
  // A missing scene, a missing model folder, the global strategy without a
  // sensor position.
  auto r = RunPercept({"recognize", "--scene", dir + "/none.pcd", "--models", dir, "--out", dir + "/o"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("none.pcd"), std::string::npos) << r.err;
  r = RunPercept({"recognize", "--scene", dir + "/scene.xyz", "--models", dir + "/nomodels", "--out",
                  dir + "/o"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("nomodels"), std::string::npos) << r.err;
  r = RunPercept({"recognize", "--scene", dir + "/scene.xyz", "--models", dir + "/scene.xyz",
                  "--out", dir + "/o", "--method", "global", "--viewpoint", "outward"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("--viewpoint x,y,z"), std::string::npos) << r.err;
  r = RunPercept({"recognize", "--scene", dir + "/scene.xyz", "--models", dir + "/scene.xyz",
                  "--out", dir + "/o", "--viewpoint", "1,2"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  // A 3-point model: too few points, a runtime failure naming the model.
  r = RunPercept({"recognize", "--scene", dir + "/scene.xyz", "--models", dir + "/scene.xyz",
                  "--out", dir + "/o"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("scene.xyz"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/o/detections.json"));
}

}  // namespace
}  // namespace percept
