// SIFT extraction and matching on Herz-Jesu-P8, checked against the ground
// truth cameras: the fundamental matrix built from them must agree with the
// matches. The full-resolution shared copy (3072x2048) skips when absent; the
// embedded half-resolution copy never skips.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "percept/features/features.h"
#include "percept/features/matching.h"

namespace percept::features {
namespace {

namespace fs = std::filesystem;

const std::string kShared = PERCEPT_SHARED_DATASETS "/sfm/herz-jesus-p8";
const std::string kEmbedded = PERCEPT_SOURCE_DIR "/datasets/herz-jesus-p8";

// A Strecha .camera file: K, distortion, R (camera to world), centre t.
struct GtCamera {
  Eigen::Matrix3d K, R;
  Eigen::Vector3d t;
};

bool ReadCamera(const std::string& path, GtCamera* cam) {
  std::ifstream in(path);
  double v[21];
  for (double& x : v) {
    if (!(in >> x)) return false;
  }
  cam->K << v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8];
  cam->R << v[12], v[13], v[14], v[15], v[16], v[17], v[18], v[19], v[20];
  double t[3];
  for (double& x : t) {
    if (!(in >> x)) return false;
  }
  cam->t << t[0], t[1], t[2];
  return true;
}

// x ~ K R^T (X - t): camera 1 coordinates X1 = R1^T (X - t1), so
// X2 = R2^T R1 X1 + R2^T (t1 - t2), E = [b]x R and F = K2^-T E K1^-1, in
// pixels with COLMAP's convention (as the dataset README states).
Eigen::Matrix3d Fundamental(const GtCamera& c1, const GtCamera& c2) {
  const Eigen::Matrix3d R = c2.R.transpose() * c1.R;
  const Eigen::Vector3d b = c2.R.transpose() * (c1.t - c2.t);
  Eigen::Matrix3d bx;
  bx << 0, -b.z(), b.y(), b.z(), 0, -b.x(), -b.y(), b.x(), 0;
  return c2.K.inverse().transpose() * bx * R * c1.K.inverse();
}

struct EpipolarStats {
  size_t n = 0;
  double median_epipolar = 0;  // distance of x2 to the epipolar line of x1, px
  double median_sampson = 0;   // first-order geometric error, px
  double fraction_below_2px = 0;
};

double Median(std::vector<double> v) {
  std::nth_element(v.begin(),
                   v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2),
                   v.end());
  return v[v.size() / 2];
}

EpipolarStats Evaluate(const FeatureSet& f1, const FeatureSet& f2,
                       const std::vector<Match>& matches,
                       const Eigen::Matrix3d& F) {
  std::vector<double> epi, sampson;
  int below = 0;
  for (const Match& m : matches) {
    const Eigen::Vector3d x1(f1.keypoints[m.idx1].x, f1.keypoints[m.idx1].y, 1);
    const Eigen::Vector3d x2(f2.keypoints[m.idx2].x, f2.keypoints[m.idx2].y, 1);
    const Eigen::Vector3d l2 = F * x1, l1 = F.transpose() * x2;
    const double e = x2.dot(l2);
    const double d = std::abs(e) / std::hypot(l2.x(), l2.y());
    epi.push_back(d);
    sampson.push_back(std::abs(e) /
                      std::sqrt(l2.x() * l2.x() + l2.y() * l2.y() +
                                l1.x() * l1.x() + l1.y() * l1.y()));
    if (d < 2.0) ++below;
  }
  EpipolarStats s;
  s.n = matches.size();
  if (!matches.empty()) {
    s.median_epipolar = Median(epi);
    s.median_sampson = Median(sampson);
    s.fraction_below_2px = static_cast<double>(below) / matches.size();
  }
  return s;
}

void Print(const char* what, const EpipolarStats& s) {
  std::printf(
      "[ %s ] %zu matches, median epipolar distance %.3f px, median Sampson "
      "%.3f px, "
      "%.1f%% below 2 px\n",
      what, s.n, s.median_epipolar, s.median_sampson,
      100 * s.fraction_below_2px);
}

// Extracts SIFT (default options: 8192 features, max_image_size 3200) from
// 0000 and 0001 of a copy.
void Extract(const std::string& images, FeatureSet* f1, FeatureSet* f2) {
  auto a = ExtractFeatures(images + "/0000.jpg", FeatureOptions());
  auto b = ExtractFeatures(images + "/0001.jpg", FeatureOptions());
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  *f1 = std::move(*a);
  *f2 = std::move(*b);
}

// Matches the pair with and without the mutual check and compares with the
// ground truth.
void CheckPair(const FeatureSet* f1, const FeatureSet* f2,
               const std::string& cameras, size_t min_matches,
               double max_median_px, const char* label) {
  GtCamera c1, c2;
  ASSERT_TRUE(ReadCamera(cameras + "/0000.jpg.camera", &c1)) << cameras;
  ASSERT_TRUE(ReadCamera(cameras + "/0001.jpg.camera", &c2)) << cameras;
  std::printf("[ %s ] %zu and %zu SIFT features\n", label, f1->size(),
              f2->size());
  MatchOptions mo;
  mo.ratio = 0.8;
  const std::vector<Match> plain = MatchFeatures(*f1, *f2, mo);
  mo.cross_check = true;
  const std::vector<Match> mutual = MatchFeatures(*f1, *f2, mo);
  const Eigen::Matrix3d F = Fundamental(c1, c2);
  const EpipolarStats sp = Evaluate(*f1, *f2, plain, F);
  const EpipolarStats sm = Evaluate(*f1, *f2, mutual, F);
  Print(label, sp);
  Print((std::string(label) + ", mutual").c_str(), sm);
  EXPECT_GT(plain.size(), min_matches);
  EXPECT_LT(sp.median_epipolar, max_median_px);
  EXPECT_LT(sp.median_sampson, max_median_px);
  EXPECT_GT(sp.fraction_below_2px, 0.5);  // most ratio-test matches are correct
  EXPECT_LT(mutual.size(), plain.size());
  EXPECT_GE(sm.fraction_below_2px, sp.fraction_below_2px);
  // The mutual matches are a subset of the plain ones.
  std::map<uint32_t, uint32_t> by_idx1;
  for (const Match& m : plain) by_idx1[m.idx1] = m.idx2;
  for (const Match& m : mutual) {
    auto it = by_idx1.find(m.idx1);
    ASSERT_TRUE(it != by_idx1.end() && it->second == m.idx2) << m.idx1;
  }
}

TEST(HerzJesuFull, EightThousandSiftFeaturesAndGoodMatches) {
  const std::string images = kShared + "/images";
  if (!fs::exists(images + "/0000.jpg") || !fs::exists(images + "/0001.jpg")) {
    GTEST_SKIP() << "shared dataset absent: " << images;
  }
  if (!fs::exists(kShared + "/gt_dense_cameras/0000.jpg.camera")) {
    GTEST_SKIP() << "ground truth absent: " << kShared + "/gt_dense_cameras";
  }
  FeatureSet f1, f2;
  ASSERT_NO_FATAL_FAILURE(Extract(images, &f1, &f2));
  // At 3072x2048 OpenCV's SIFT finds about 15-22 thousand keypoints, so the
  // selection (whole scale levels) keeps at least max_features locations,
  // with up to two orientations each.
  for (const FeatureSet* f : {&f1, &f2}) {
    std::set<std::tuple<float, float, float>> locations;
    for (const Keypoint& k : f->keypoints) locations.insert({k.x, k.y, k.scale});
    EXPECT_GE(locations.size(), 8192u);
    EXPECT_LE(f->size(), 2 * locations.size());
    EXPECT_EQ(f->image_width, 3072u);
    EXPECT_EQ(f->image_height, 2048u);
  }
  CheckPair(&f1, &f2, kShared + "/gt_dense_cameras", 2000, 2.0, "3072x2048");
}

TEST(HerzJesuEmbedded, SiftMatchesAgreeWithGroundTruth) {
  FeatureSet f1, f2;
  ASSERT_NO_FATAL_FAILURE(Extract(kEmbedded + "/images", &f1, &f2));
  EXPECT_EQ(f1.image_width, 1536u);
  EXPECT_EQ(f1.image_height, 1024u);
  CheckPair(&f1, &f2, kEmbedded + "/gt", 1000, 1.0, "1536x1024");
}

}  // namespace
}  // namespace percept::features
