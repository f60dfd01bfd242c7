// The SfM front end end to end (import_images, features, matching,
// verification) through the CLI, checked against ground-truth cameras:
// the relative rotation of each adjacent pair from E, and its inlier count.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "integration/run_util.h"
#include "percept/core/pose.h"
#include "percept/geometry/camera_evaluation.h"
#include "percept/stages/geometry.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::RunPercept;

struct PairCheck {
  std::string name1, name2;
  double rotation_error_deg = 0;
  size_t inliers = 0;
  std::string config;
};

// Runs the front end on `images` (sequential pairs) and compares each pair's
// relative rotation with the ground truth in `gt_dir` (Strecha format).
std::vector<PairCheck> RunAndCompare(const std::string& tag, const std::string& images,
                                     const std::string& gt_dir, const std::string& params,
                                     double max_error_px) {
  const std::string dir = (fs::path(::testing::TempDir()) / ("frontend_" + tag)).lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir + "/c.yaml") << "version: 1\nworkspace: ws\nstages:\n"
                                 << "  - import_images: {path: " << images
                                 << ", camera: {model: PINHOLE, params: [" << params << "], single: true}}\n"
                                 << "  - features: {max_features: 8192}\n"
                                 << "  - matching: {pairs: sequential, window: 1}\n"
                                 << "  - verification: {min_inliers: 15, max_error_px: " << max_error_px
                                 << "}\n";
  auto r = RunPercept({"run", dir + "/c.yaml"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(dir + "/ws/import_images/images.json");
  const json images_json = json::parse(in);
  std::map<uint32_t, std::string> names;
  for (const auto& im : images_json["images"]) names[im["id"]] = im["name"];
  auto gt = geometry::ReadStrechaCameras(gt_dir);
  EXPECT_TRUE(gt.ok()) << gt.status().message();
  std::map<std::string, Rigid3> gt_by_name;
  for (const auto& p : *gt) gt_by_name[p.name] = p.cam_from_world;
  auto pairs = stages::ReadTwoViewGeometries(dir + "/ws/verification/two_view_geometries.bin");
  EXPECT_TRUE(pairs.ok()) << pairs.status().message();
  std::vector<PairCheck> out;
  for (const auto& p : *pairs) {
    PairCheck c;
    c.name1 = names[p.image1];
    c.name2 = names[p.image2];
    const Rigid3 gt_rel = gt_by_name.at(c.name2) * gt_by_name.at(c.name1).Inverse();
    c.rotation_error_deg =
        RotationAngleDeg(p.geometry.cam2_from_cam1.rotation.conjugate() * gt_rel.rotation);
    c.inliers = p.geometry.inliers.size();
    c.config = geometry::TwoViewConfigName(p.geometry.config);
    std::cout << tag << " " << c.name1 << "-" << c.name2 << ": " << c.config << ", "
              << c.inliers << " inliers, rotation error " << c.rotation_error_deg << " deg\n";
    out.push_back(c);
  }
  return out;
}

TEST(FrontEnd, HerzJesuFullResolutionAdjacentPairs) {
  const std::string root = std::string(PERCEPT_SHARED_DATASETS) + "/sfm/herz-jesus-p8";
  if (!fs::exists(root + "/images/0000.jpg")) GTEST_SKIP() << "shared dataset absent: " << root;
  const auto checks = RunAndCompare("full", root + "/images", root + "/gt_dense_cameras",
                                    "2759.48, 2764.16, 1520.69, 1006.81", 4.0);
  ASSERT_EQ(checks.size(), 7u);
  for (const auto& c : checks) {
    EXPECT_EQ(c.config, "calibrated") << c.name1 << "-" << c.name2;
    // Issue 3's acceptance margins: within 0.3 deg of the ground truth, and at
    // least 1000 inliers per adjacent pair.
    EXPECT_LT(c.rotation_error_deg, 0.3) << c.name1 << "-" << c.name2;
    EXPECT_GE(c.inliers, 1000u) << c.name1 << "-" << c.name2;
  }
}

TEST(FrontEnd, EmbeddedHalfResolutionAdjacentPairs) {
  const std::string root = std::string(PERCEPT_SOURCE_DIR) + "/datasets/herz-jesus-p8";
  // 2 px here is the angular threshold of 4 px at full resolution. With 4 px
  // the homography of the flat facade of images 5-7 explains 80-81% of the
  // essential matrix's inliers, just over the planar threshold (0.8).
  const auto checks = RunAndCompare("half", root + "/images", root + "/gt",
                                    "1379.74, 1382.08, 760.345, 503.405", 2.0);
  ASSERT_EQ(checks.size(), 7u);
  for (const auto& c : checks) {
    EXPECT_EQ(c.config, "calibrated") << c.name1 << "-" << c.name2;
    // Half the resolution: pixel noise doubles in angle, so a wider margin.
    EXPECT_LT(c.rotation_error_deg, 0.5) << c.name1 << "-" << c.name2;
    EXPECT_GE(c.inliers, 300u) << c.name1 << "-" << c.name2;
  }
}

// Issue 3's bad input: images of different sizes. Each image gets its own
// camera (the focal prior scales with the image), and the pair verifies; a
// single shared camera is refused, naming both images and their sizes.
TEST(FrontEnd, ImagesOfDifferentSizes) {
  const std::string images = std::string(PERCEPT_SOURCE_DIR) + "/datasets/herz-jesus-p8/images";
  const std::string dir =
      (fs::path(::testing::TempDir()) / "frontend_sizes").lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir + "/imgs");
  fs::copy_file(images + "/0000.jpg", dir + "/imgs/0000.jpg");
  const cv::Mat second = cv::imread(images + "/0001.jpg");
  ASSERT_FALSE(second.empty());
  cv::Mat small;
  cv::resize(second, small, cv::Size(1024, 683), 0, 0, cv::INTER_AREA);
  ASSERT_TRUE(cv::imwrite(dir + "/imgs/0001.png", small));
  for (const bool single : {false, true}) {
    SCOPED_TRACE(single ? "single camera" : "a camera per image");
    const std::string config = dir + (single ? "/single.yaml" : "/each.yaml");
    std::ofstream(config) << "version: 1\nstages:\n"
                          << "  - import_images: {path: " << dir << "/imgs, camera: {single: "
                          << (single ? "true" : "false") << "}}\n"
                          << "  - features: {}\n  - matching: {}\n  - verification: {}\n";
    const std::string ws = dir + (single ? "/ws_single" : "/ws_each");
    auto r = RunPercept({"run", config, "--workspace", ws});
    if (single) {
      EXPECT_EQ(r.exit_code, 1) << r.err;
      EXPECT_NE(r.err.find("0001.png is 1024x683 while " + dir + "/imgs/0000.jpg is 1536x1024"),
                std::string::npos)
          << r.err;
      EXPECT_FALSE(fs::exists(ws + "/features")) << "nothing after the failed stage";
      continue;
    }
    ASSERT_EQ(r.exit_code, 0) << r.err;
    std::ifstream in(ws + "/report.json");
    const json report = json::parse(in);
    const json* verification = nullptr;
    for (const auto& st : report["stages"]) {
      if (st["id"] == "verification") verification = &st;
    }
    ASSERT_NE(verification, nullptr);
    EXPECT_EQ((*verification)["metrics"]["pairs_verified"], 1);
    EXPECT_GE((*verification)["metrics"]["inliers_median"].get<double>(), 300.0);
  }
}

}  // namespace
}  // namespace percept
