#include <filesystem>

#include <gtest/gtest.h>

#include "percept/core/atomic_file.h"
#include "percept/stages/geometry.h"

namespace percept::stages {
namespace {

namespace fs = std::filesystem;

std::vector<VerifiedPair> Sample() {
  std::vector<VerifiedPair> pairs(3);
  pairs[0].image1 = 1;
  pairs[0].image2 = 2;
  pairs[0].num_matches = 10;
  pairs[0].geometry.config = geometry::TwoViewConfig::kCalibrated;
  pairs[0].geometry.E = Eigen::Matrix3d::Random();
  pairs[0].geometry.F = Eigen::Matrix3d::Random();
  pairs[0].geometry.H = Eigen::Matrix3d::Random();
  pairs[0].geometry.cam2_from_cam1 =
      Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized())),
             Eigen::Vector3d(0.6, 0, 0.8));
  pairs[0].geometry.inliers = {0, 3, 9};
  pairs[0].geometry.h_f_inlier_ratio = 0.25;
  pairs[0].geometry.median_tri_angle_deg = 4.5;
  pairs[1].image1 = 1;
  pairs[1].image2 = 3;
  pairs[1].geometry.config = geometry::TwoViewConfig::kUnverified;
  pairs[1].geometry.reason = "3 inliers, below min_inliers 15";
  pairs[2].image1 = 2;
  pairs[2].image2 = 3;
  pairs[2].num_matches = 2;
  pairs[2].geometry.config = geometry::TwoViewConfig::kPanoramic;
  pairs[2].geometry.inliers = {1};
  return pairs;
}

std::string Path(const std::string& name) {
  return (fs::path(::testing::TempDir()) / "tvg" / name).string();
}

TEST(TwoViewArtifact, RoundTripIsExact) {
  const auto pairs = Sample();
  ASSERT_TRUE(WriteTwoViewGeometries(pairs, Path("a.bin")).ok());
  auto back = ReadTwoViewGeometries(Path("a.bin"));
  ASSERT_TRUE(back.ok()) << back.status().message();
  ASSERT_EQ(back->size(), pairs.size());
  for (size_t i = 0; i < pairs.size(); ++i) {
    const auto& a = pairs[i];
    const auto& b = (*back)[i];
    EXPECT_EQ(a.image1, b.image1);
    EXPECT_EQ(a.image2, b.image2);
    EXPECT_EQ(a.num_matches, b.num_matches);
    EXPECT_EQ(a.geometry.config, b.geometry.config);
    EXPECT_EQ(a.geometry.E, b.geometry.E);
    EXPECT_EQ(a.geometry.F, b.geometry.F);
    EXPECT_EQ(a.geometry.H, b.geometry.H);
    EXPECT_EQ(a.geometry.cam2_from_cam1.rotation.coeffs(), b.geometry.cam2_from_cam1.rotation.coeffs());
    EXPECT_EQ(a.geometry.cam2_from_cam1.translation, b.geometry.cam2_from_cam1.translation);
    EXPECT_EQ(a.geometry.inliers, b.geometry.inliers);
    EXPECT_EQ(a.geometry.h_f_inlier_ratio, b.geometry.h_f_inlier_ratio);
    EXPECT_EQ(a.geometry.median_tri_angle_deg, b.geometry.median_tri_angle_deg);
    EXPECT_EQ(a.geometry.reason, b.geometry.reason);
  }
}

TEST(TwoViewArtifact, CorruptFilesNameFileAndOffset) {
  ASSERT_TRUE(WriteTwoViewGeometries(Sample(), Path("good.bin")).ok());
  const std::string good = *ReadFile(Path("good.bin"));
  struct Case {
    std::string name, data, expect;
  };
  std::string bad_magic = good;
  bad_magic[0] = 'X';
  std::string bad_version = good;
  bad_version[6] = 9;
  std::string huge = good;
  huge[10] = '\x7f';  // pair count with a huge high byte... (bytes 10..17)
  huge[17] = '\x7f';
  std::string bad_config = good;
  bad_config[18 + 12] = 42;
  const std::vector<Case> cases = {
      {"empty.bin", "", "byte 0: expected 6 bytes for the file signature"},
      {"magic.bin", bad_magic, "byte 0: expected the signature PTVG"},
      {"version.bin", bad_version, "byte 6: expected format version 1, got 9"},
      {"huge.bin", huge, "byte 18: expected a count of pairs that fits"},
      {"config.bin", bad_config, "byte 30: expected a two-view configuration 0-6, got 42"},
      {"cut.bin", good.substr(0, good.size() - 2), "expected 4 bytes for the reason, the file ends first"},
      {"cut_inliers.bin", good.substr(0, good.size() - 5), "expected a count of inliers that fits in the 3 bytes"},
      {"trailing.bin", good + "xx", "expected the end of the file, found 2 more bytes"},
  };
  for (const Case& c : cases) {
    ASSERT_TRUE(WriteFileAtomic(Path(c.name), c.data).ok());
    auto r = ReadTwoViewGeometries(Path(c.name));
    ASSERT_FALSE(r.ok()) << c.name;
    EXPECT_EQ(r.status().code(), StatusCode::kParseError) << c.name;
    EXPECT_NE(r.status().message().find(Path(c.name) + ": "), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos) << r.status().message();
  }
  // An inlier index past the pair's matches.
  auto pairs = Sample();
  pairs[0].geometry.inliers = {0, 10};
  ASSERT_TRUE(WriteTwoViewGeometries(pairs, Path("inlier.bin")).ok());
  auto r = ReadTwoViewGeometries(Path("inlier.bin"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("expected an inlier index below the pair's 10 matches, got 10"),
            std::string::npos)
      << r.status().message();
}

}  // namespace
}  // namespace percept::stages
