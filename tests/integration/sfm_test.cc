// Structure from motion end to end through the CLI (`percept run` on the
// default config, `percept reconstruct`), checked against ground-truth
// cameras after a similarity alignment, plus the bad-input cases of the
// mapper (a single image, identical images, blank images, a stray image).
#include <filesystem>
#include <fstream>
#include <iostream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "integration/run_util.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::RunPercept;

const std::string kShared = PERCEPT_SHARED_DATASETS;
const std::string kSource = PERCEPT_SOURCE_DIR;

std::string FreshDir(const std::string& tag) {
  const std::string dir =
      (fs::path(::testing::TempDir()) / ("sfm_" + tag)).lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

json ReadJson(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    ADD_FAILURE() << "missing " << path;
    return json::object();
  }
  return json::parse(in);
}

json StageMetrics(const std::string& workspace, const std::string& stage) {
  const json report = ReadJson(workspace + "/report.json");
  for (const auto& s : report.value("stages", json::array())) {
    if (s["id"] == stage) return s["metrics"];
  }
  ADD_FAILURE() << "no stage " << stage << " in " << workspace << "/report.json";
  return json::object();
}

void ExpectStandardOutputs(const std::string& ws) {
  for (const char* f : {"sparse/0/cameras.txt", "sparse/0/images.txt", "sparse/0/points3D.txt",
                        "sparse/0/cameras.bin", "sparse/0/images.bin", "sparse/0/points3D.bin",
                        "points.ply", "report.json"}) {
    EXPECT_TRUE(fs::exists(ws + "/" + f)) << ws << "/" << f;
  }
}

// The default pipeline on the embedded half-resolution Herz-Jesu (never
// skipped): every image registered, cameras close to the ground truth.
TEST(SfmTest, DefaultConfigReconstructsTheEmbeddedHerzJesu) {
  const std::string dir = FreshDir("default");
  const std::string ws = dir + "/ws";
  auto r = RunPercept({"run", kSource + "/configs/default.yaml", "--workspace", ws});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ExpectStandardOutputs(ws);
  const json sfm = StageMetrics(ws, "sfm");
  EXPECT_EQ(sfm.value("images_registered", 0), 8);
  const json ev = ReadJson(ws + "/evaluate/evaluation.json");
  EXPECT_EQ(ev.value("matched_images", 0), 8);
  const double centre = ev["center_error"]["median"], rot = ev["rotation_error_deg"]["median"];
  std::cout << "[ measured ] embedded Herz-Jesu (1536x1024): median centre error "
            << centre * 1000 << " mm, rotation " << rot << " deg\n";
  // Measured 2026-12-13: 4.5 mm and 0.112 deg at half resolution; 2026-12-23
  // (features counted as COLMAP counts them): 2.62 mm and 0.058 deg.
  EXPECT_LT(centre, 0.004);
  EXPECT_LT(rot, 0.1);
}

struct Evaluation {
  int registered = 0;
  double centre = 1e9, rotation = 1e9;
  double shared_rotation = 1e9, relative_rotation = 1e9;  // degrees
};

Evaluation Reconstruct(const std::string& tag, const std::vector<std::string>& extra) {
  const std::string ws = FreshDir(tag) + "/ws";
  std::vector<std::string> args = {"reconstruct", "--workspace", ws};
  args.insert(args.end(), extra.begin(), extra.end());
  auto r = RunPercept(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  Evaluation e;
  if (r.exit_code != 0) return e;
  ExpectStandardOutputs(ws);
  EXPECT_TRUE(fs::exists(ws + "/reconstruct.yaml"));
  e.registered = StageMetrics(ws, "sfm").value("images_registered", 0);
  const json ev = ReadJson(ws + "/evaluate/evaluation.json");
  e.centre = ev["center_error"]["median"];
  e.rotation = ev["rotation_error_deg"]["median"];
  e.shared_rotation = ev["shared_rotation_deg"];
  e.relative_rotation = ev["relative_rotation_error_deg"]["median"];
  std::cout << "[ measured ] " << tag << ": " << e.registered << " registered, median centre "
            << e.centre * 1000 << " mm, rotation " << e.rotation << " deg (shared "
            << e.shared_rotation << ", relative " << e.relative_rotation << ")\n";
  return e;
}

TEST(SfmTest, HerzJesuFullResolutionWithKnownIntrinsics) {
  const std::string data = kShared + "/sfm/herz-jesus-p8";
  if (!fs::exists(data + "/images")) GTEST_SKIP() << "shared dataset absent: " << data;
  const Evaluation e = Reconstruct(
      "herz_k", {"--images", data + "/images", "--intrinsics", "2759.48,2764.16,1520.69,1006.81",
                 "--single-camera", "--ground-truth", data + "/gt_dense_cameras"});
  EXPECT_EQ(e.registered, 8);
  // Measured 2026-12-23: 2.87 mm and 0.108 deg, of which 0.106 deg is one
  // rotation shared by all cameras; the relative rotations are within a median
  // 0.026 deg. COLMAP 3.8's shared model of these images: 2.92 mm and 0.099 deg,
  // shared 0.102, relative 0.024. The goal is 3 mm and 0.1 deg; the
  // margins guard what we have.
  EXPECT_LE(e.centre, 0.0038);
  EXPECT_LE(e.rotation, 0.12);
  EXPECT_LE(e.relative_rotation, 0.04);
}

TEST(SfmTest, HerzJesuFullResolutionWithThePriorFocalLength) {
  const std::string data = kShared + "/sfm/herz-jesus-p8";
  if (!fs::exists(data + "/images")) GTEST_SKIP() << "shared dataset absent: " << data;
  const Evaluation e = Reconstruct(
      "herz_prior", {"--images", data + "/images", "--single-camera", "--ground-truth",
                     data + "/gt_dense_cameras"});
  EXPECT_EQ(e.registered, 8);
  EXPECT_LE(e.centre, 0.010);  // issue goal without K: 10 mm (measured 7.0 mm)
}

TEST(SfmTest, MiddleburyTempleSparseRingWithKnownIntrinsics) {
  const std::string data = kShared + "/sfm/middlebury-templesparsering";
  if (!fs::exists(data + "/templeSR_par.txt")) GTEST_SKIP() << "shared dataset absent: " << data;
  // K from templeSR_par.txt; the principal point moved by +0.5 px to COLMAP's
  // pixel-centre convention.
  const Evaluation e = Reconstruct(
      "temple", {"--images", data, "--intrinsics", "1520.4,1525.9,302.82,247.37",
                 "--single-camera", "--ground-truth", data + "/templeSR_par.txt"});
  EXPECT_EQ(e.registered, 16);
  // Measured 2.8 mm and 0.38 deg; the margin is loose (the cameras are about
  // 0.6 m from the object).
  EXPECT_LT(e.centre, 0.01);
  EXPECT_LT(e.rotation, 1.0);
}

// --- bad input -------------------------------------------------------------

std::string CopyImages(const std::string& dir, const std::vector<std::pair<std::string, std::string>>& files) {
  const std::string images = dir + "/images";
  fs::create_directories(images);
  for (const auto& [src, name] : files) fs::copy_file(src, images + "/" + name);
  return images;
}

std::string Embedded(const std::string& name) {
  return kSource + "/datasets/herz-jesus-p8/images/" + name;
}

TEST(SfmTest, ASingleImageFailsWithAReason) {
  const std::string dir = FreshDir("single");
  const std::string images = CopyImages(dir, {{Embedded("0000.jpg"), "0000.jpg"}});
  auto r = RunPercept({"reconstruct", "--images", images, "--workspace", dir + "/ws"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("no model could be built"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("no verified pair"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/ws/sparse/0"));
}

TEST(SfmTest, IdenticalImagesFailWithAReason) {
  const std::string dir = FreshDir("identical");
  const std::string images = CopyImages(
      dir, {{Embedded("0003.jpg"), "a.jpg"}, {Embedded("0003.jpg"), "b.jpg"}, {Embedded("0003.jpg"), "c.jpg"}});
  auto r = RunPercept({"reconstruct", "--images", images, "--workspace", dir + "/ws"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("no model could be built"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/ws/sparse/0"));
}

TEST(SfmTest, BlankImagesFailWithAReason) {
  const std::string dir = FreshDir("blank");
  fs::create_directories(dir + "/images");
  for (int i = 0; i < 3; ++i) {
    const cv::Mat grey(480, 640, CV_8UC1, cv::Scalar(128));
    ASSERT_TRUE(cv::imwrite(dir + "/images/blank" + std::to_string(i) + ".png", grey));
  }
  auto r = RunPercept({"reconstruct", "--images", dir + "/images", "--workspace", dir + "/ws"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("no model could be built"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("no verified pair"), std::string::npos) << r.err;
}

// Two unrelated sets (the embedded Herz-Jesu and four Sceaux Castle photos):
// one model each, published as sparse/0 (the larger) and sparse/1.
TEST(SfmTest, TwoUnrelatedSetsGiveTwoModels) {
  const std::string sceaux = kShared + "/sfm/sceaux-castle/images";
  if (!fs::exists(sceaux + "/100_7100.JPG")) GTEST_SKIP() << "shared dataset absent: " << sceaux;
  const std::string dir = FreshDir("mixed");
  std::vector<std::pair<std::string, std::string>> files;
  for (int i = 0; i < 8; ++i) {
    const std::string n = "000" + std::to_string(i) + ".jpg";
    files.push_back({Embedded(n), n});
  }
  for (int i = 0; i < 4; ++i) {
    const std::string n = "100_710" + std::to_string(i) + ".JPG";
    files.push_back({sceaux + "/" + n, n});
  }
  const std::string images = CopyImages(dir, files);
  auto r = RunPercept({"reconstruct", "--images", images, "--workspace", dir + "/ws"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json sfm = StageMetrics(dir + "/ws", "sfm");
  ASSERT_EQ(sfm["models"].size(), 2u) << sfm.dump();
  EXPECT_EQ(sfm["models"][0]["images"], 8);
  EXPECT_EQ(sfm["models"][1]["images"], 4);
  EXPECT_TRUE(fs::exists(dir + "/ws/sparse/1/images.txt"));
  EXPECT_TRUE(fs::exists(dir + "/ws/sparse/1/points3D.bin"));
  EXPECT_FALSE(fs::exists(dir + "/ws/sparse/2"));
}

TEST(SfmTest, AStrayImageIsLeftOutAndReported) {
  const std::string data = kShared + "/sfm/sceaux-castle/images/100_7100.JPG";
  if (!fs::exists(data)) GTEST_SKIP() << "shared dataset absent: " << data;
  const std::string dir = FreshDir("stray");
  std::vector<std::pair<std::string, std::string>> files;
  for (int i = 0; i < 8; ++i) {
    const std::string n = "000" + std::to_string(i) + ".jpg";
    files.push_back({Embedded(n), n});
  }
  files.push_back({data, "stray.jpg"});
  const std::string images = CopyImages(dir, files);
  auto r = RunPercept({"reconstruct", "--images", images, "--workspace", dir + "/ws", "--intrinsics",
                       "1379.74,1382.08,760.345,503.405"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json sfm = StageMetrics(dir + "/ws", "sfm");
  EXPECT_EQ(sfm.value("images_registered", 0), 8);
  bool stray_reported = false;
  for (const auto& u : sfm["unregistered"]) stray_reported |= u["name"] == "stray.jpg";
  EXPECT_TRUE(stray_reported) << sfm.dump();
  EXPECT_NE(r.out.find("not registered"), std::string::npos) << r.out;
}

TEST(SfmTest, ReconstructRejectsBadArguments) {
  const std::string dir = FreshDir("args");
  auto r = RunPercept({"reconstruct", "--images", dir + "/nope", "--workspace", dir + "/ws"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("not a folder"), std::string::npos) << r.err;
  r = RunPercept({"reconstruct", "--images", dir, "--workspace", dir + "/ws", "--intrinsics", "1,2,3"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("fx,fy,cx,cy"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace percept
