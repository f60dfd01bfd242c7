// `percept recognize` through the CLI: PCL's milk carton in its Kinect scene
// (../shared/datasets/3d/recognition; skipped when absent), and bad input.
#include <filesystem>
#include <fstream>
#include <cstring>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "integration/run_util.h"
#include "percept/cloud/io.h"
#include "percept/core/atomic_file.h"
#include "percept/core/ply.h"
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
  auto r = RunPercept({"train-3d", "--models", kMilk + "/milk.pcd", "--out", dir + "/milk.r3d",
                       "--global-descriptor", "cvfh"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("version 2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("42 views"), std::string::npos) << r.out;
  r = RunPercept({"recognize", "--scene", kMilk + "/milk_cartoon_all_small_clorox.pcd", "--models",
                  dir + "/milk.r3d", "--out", dir + "/out"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/out/detections.json");
  const nlohmann::json d = nlohmann::json::parse(in);
  ASSERT_GE(d["detections"].size(), 1u);
  EXPECT_EQ(d["detections"][0]["model"], "milk");
  // The global strategy with the library's CVFH views (none rendered now):
  // the carton alone, near its true position.
  r = RunPercept({"recognize", "--scene", kMilk + "/milk_cartoon_all_small_clorox.pcd", "--models",
                  dir + "/milk.r3d", "--method", "global", "--global-descriptor", "cvfh", "--out",
                  dir + "/global"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  {
    std::ifstream gin(dir + "/global/detections.json");
    const nlohmann::json g = nlohmann::json::parse(gin);
    ASSERT_EQ(g["detections"].size(), 1u) << r.out;
    EXPECT_EQ(g["models"][0]["views"].get<int>(), 42);
    auto gt = cloud::ReadTransform(kMilk + "/gt_milk_to_scene.txt");
    ASSERT_TRUE(gt.ok()) << gt.status().ToString();
    for (int row = 0; row < 3; ++row) {
      EXPECT_NEAR(g["detections"][0]["pose"][row * 4 + 3].get<double>(), (*gt)(row, 3), 0.03);
    }
  }
  // Views of another descriptor than the library's: refused, saying how to
  // rebuild.
  r = RunPercept({"recognize", "--scene", kMilk + "/milk_cartoon_all_small_clorox.pcd", "--models",
                  dir + "/milk.r3d", "--method", "global", "--out", dir + "/global2"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("--global-descriptor vfh"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/global2/detections.json"));
  // Or of another subdivision (the library's 42 views, 12 asked).
  r = RunPercept({"recognize", "--scene", kMilk + "/milk_cartoon_all_small_clorox.pcd", "--models",
                  dir + "/milk.r3d", "--method", "global", "--global-descriptor", "cvfh",
                  "--view-subdivisions", "0", "--out", dir + "/global3"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("(subdivisions 1), not the requested cvfh (subdivisions 0)"), std::string::npos)
      << r.err;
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

// keypoints_3d -> descriptors_3d in a pipeline: a curved cloud (an
// ellipsoid), uniform keypoints, FPFH at each; descriptors.bin read back by
// hand (its documented layout).
TEST(Features3dStages, KeypointsThenDescriptorsWriteTheDocumentedFiles) {
  const std::string dir = FreshDir("features");
  std::mt19937_64 rng(4);
  std::normal_distribution<double> g(0, 1);
  PointSet cloud;
  cloud.positions.resize(3, 20000);
  for (Eigen::Index i = 0; i < 20000; ++i) {
    const Eigen::Vector3d u = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    cloud.positions.col(i) = u.cwiseProduct(Eigen::Vector3d(0.1, 0.07, 0.05)) + Eigen::Vector3d(0, 0, 1);
  }
  ASSERT_TRUE(WriteFileAtomic(dir + "/cloud.ply", PointSetToPly(cloud, true)).ok());
  std::ofstream(dir + "/f.yaml") << "version: 1\nstages:\n  - load_cloud: {path: cloud.ply}\n"
                                    "  - keypoints_3d: {method: uniform}\n"
                                    "  - descriptors_3d: {descriptor: fpfh}\n";
  const auto r = RunPercept({"run", dir + "/f.yaml", "--workspace", dir + "/ws"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  auto kp = cloud::ReadCloud(dir + "/ws/keypoints_3d/keypoints/keypoints.ply");
  ASSERT_TRUE(kp.ok()) << kp.status().ToString();
  ASSERT_GT(kp->size(), 20u);
  std::ifstream in(dir + "/ws/descriptors_3d/descriptors.bin", std::ios::binary);
  ASSERT_TRUE(in);
  char magic[8];
  uint32_t version = 0, type = 9, bins = 0;
  uint64_t count = 0;
  in.read(magic, 8);
  in.read(reinterpret_cast<char*>(&version), 4);
  in.read(reinterpret_cast<char*>(&type), 4);
  in.read(reinterpret_cast<char*>(&bins), 4);
  in.read(reinterpret_cast<char*>(&count), 8);
  EXPECT_EQ(std::string(magic, 8), "PRCPTD3D");
  EXPECT_EQ(version, 1u);
  EXPECT_EQ(type, 1u);  // fpfh
  ASSERT_EQ(bins, 33u);
  ASSERT_EQ(count, kp->size());
  size_t valid = 0;
  for (uint64_t k = 0; k < count; ++k) {
    double xyz[3];
    uint8_t ok = 0;
    float h[33];
    in.read(reinterpret_cast<char*>(xyz), sizeof(xyz));
    in.read(reinterpret_cast<char*>(&ok), 1);
    in.read(reinterpret_cast<char*>(h), sizeof(h));
    ASSERT_TRUE(in) << "record " << k;
    const Eigen::Vector3d at = kp->World(static_cast<size_t>(k));
    EXPECT_NEAR((Eigen::Vector3d(xyz[0], xyz[1], xyz[2]) - at).norm(), 0, 1e-9) << k;
    if (!ok) continue;
    ++valid;
    // FPFH: three sub-histograms of 11 bins, each normalised to 100.
    double sum = 0;
    for (float v : h) sum += v;
    EXPECT_NEAR(sum, 300.0, 0.1) << k;
  }
  in.peek();
  EXPECT_TRUE(in.eof()) << "bytes after the last record";
  EXPECT_GT(valid, count / 2);
  std::ifstream js(dir + "/ws/descriptors_3d/descriptors.json");
  const nlohmann::json summary = nlohmann::json::parse(js);
  EXPECT_EQ(summary["valid"].get<size_t>(), valid);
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
