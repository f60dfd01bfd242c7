// Tests for ExtractFeatures: positions in COLMAP's pixel convention on
// synthetic blobs, invariance of the mapping under downscaling, max_features
// and spread, determinism, descriptor quantisation, bad and unusual input
// images, and the feature type names and options.
#include "test_util.h"
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "percept/features/features.h"

namespace percept::features {
namespace {

namespace fs = std::filesystem;

const std::string kEmbedded =
    PERCEPT_SOURCE_DIR "/datasets/herz-jesus-p8/images";

class TempDir : public test::TempDir {
 public:
  TempDir() : test::TempDir("percept_extraction_test") {}
};

using test::Slurp;

using test::Spit;

std::string Save(const TempDir& dir, const std::string& name,
                 const cv::Mat& image) {
  const std::string path = dir.Sub(name);
  EXPECT_TRUE(cv::imwrite(path, image)) << path;
  return path;
}

// A bright Gaussian blob centred at (x, y) in COLMAP's convention (the centre
// of the top-left pixel is (0.5, 0.5)).
struct Blob {
  double x, y, sigma;
};

// Blobs on a jittered grid covering the whole image, sigmas in [2, 6].
std::vector<Blob> GridBlobs(int width, int height, int step, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.2 * step, 0.2 * step);
  std::uniform_real_distribution<double> sigma(2.0, 6.0);
  std::vector<Blob> blobs;
  for (int y = step / 2; y + step / 2 <= height; y += step) {
    for (int x = step / 2; x + step / 2 <= width; x += step) {
      blobs.push_back({x + jitter(rng), y + jitter(rng), sigma(rng)});
    }
  }
  return blobs;
}

// Renders the blobs (sampled at pixel centres) on a dark background, 8-bit.
cv::Mat RenderBlobs(int width, int height, const std::vector<Blob>& blobs) {
  cv::Mat image(height, width, CV_32F, cv::Scalar(40));
  for (const Blob& b : blobs) {
    const int r = static_cast<int>(std::ceil(4 * b.sigma));
    const int x0 = std::max(0, static_cast<int>(b.x) - r),
              x1 = std::min(width - 1, static_cast<int>(b.x) + r);
    const int y0 = std::max(0, static_cast<int>(b.y) - r),
              y1 = std::min(height - 1, static_cast<int>(b.y) + r);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        const double dx = x + 0.5 - b.x, dy = y + 0.5 - b.y;
        image.at<float>(y, x) += static_cast<float>(
            180 * std::exp(-(dx * dx + dy * dy) / (2 * b.sigma * b.sigma)));
      }
    }
  }
  cv::Mat out;
  image.convertTo(out, CV_8U);
  return out;
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::nth_element(v.begin(),
                   v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2),
                   v.end());
  return v[v.size() / 2];
}

FeatureOptions Options(FeatureType type, int max_features = 8192,
                       int max_image_size = 3200) {
  FeatureOptions o;
  o.type = type;
  o.max_features = max_features;
  o.max_image_size = max_image_size;
  return o;
}

void ExpectIdentical(const FeatureSet& a, const FeatureSet& b) {
  ASSERT_EQ(a.type, b.type);
  ASSERT_EQ(a.image_width, b.image_width);
  ASSERT_EQ(a.image_height, b.image_height);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.keypoints[i].x, b.keypoints[i].x) << i;
    ASSERT_EQ(a.keypoints[i].y, b.keypoints[i].y) << i;
    ASSERT_EQ(a.keypoints[i].scale, b.keypoints[i].scale) << i;
    ASSERT_EQ(a.keypoints[i].orientation, b.keypoints[i].orientation) << i;
    ASSERT_EQ(a.keypoints[i].response, b.keypoints[i].response) << i;
  }
  ASSERT_EQ(a.descriptors.rows(), b.descriptors.rows());
  ASSERT_EQ(a.descriptors.cols(), b.descriptors.cols());
  EXPECT_TRUE(a.descriptors == b.descriptors);
}

// The keypoint locations of a set (SIFT repeats a location once per dominant
// orientation), as (x, y, scale) with how many features each has.
std::map<std::tuple<float, float, float>, int> Locations(const FeatureSet& f) {
  std::map<std::tuple<float, float, float>, int> out;
  for (const Keypoint& k : f.keypoints) ++out[{k.x, k.y, k.scale}];
  return out;
}

class PerType : public ::testing::TestWithParam<FeatureType> {};
INSTANTIATE_TEST_SUITE_P(
    AllTypes, PerType,
    ::testing::Values(FeatureType::kSift, FeatureType::kRootSift,
                      FeatureType::kOrb, FeatureType::kAkaze),
    [](const auto& info) { return std::string(FeatureTypeName(info.param)); });

TEST(FeatureTypes, NamesRoundTrip) {
  for (FeatureType t : {FeatureType::kSift, FeatureType::kRootSift,
                        FeatureType::kOrb, FeatureType::kAkaze}) {
    auto parsed = FeatureTypeFromName(FeatureTypeName(t));
    ASSERT_TRUE(parsed.ok()) << parsed.status().ToString();
    EXPECT_EQ(*parsed, t);
  }
  EXPECT_STREQ(FeatureTypeName(FeatureType::kRootSift), "rootsift");
  EXPECT_EQ(*FeatureTypeFromName("SIFT"), FeatureType::kSift);
  EXPECT_FALSE(IsBinaryDescriptor(FeatureType::kSift));
  EXPECT_FALSE(IsBinaryDescriptor(FeatureType::kRootSift));
  EXPECT_TRUE(IsBinaryDescriptor(FeatureType::kOrb));
  EXPECT_TRUE(IsBinaryDescriptor(FeatureType::kAkaze));
  EXPECT_EQ(DescriptorBytes(FeatureType::kSift), 128u);
  EXPECT_EQ(DescriptorBytes(FeatureType::kRootSift), 128u);
  EXPECT_EQ(DescriptorBytes(FeatureType::kOrb), 32u);
  EXPECT_EQ(DescriptorBytes(FeatureType::kAkaze), 61u);
}

TEST(FeatureTypes, UnknownNameSuggests) {
  auto parsed = FeatureTypeFromName("sfit");
  ASSERT_FALSE(parsed.ok());
  EXPECT_EQ(parsed.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(parsed.status().message().find("'sfit'"), std::string::npos)
      << parsed.status().message();
  EXPECT_NE(parsed.status().message().find("did you mean 'sift'"),
            std::string::npos)
      << parsed.status().message();
  EXPECT_FALSE(FeatureTypeFromName("").ok());
}

TEST(FeatureOptions, Check) {
  EXPECT_TRUE(FeatureOptions().Check().ok());
  FeatureOptions o;
  o.max_features = 0;
  EXPECT_EQ(o.Check().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(o.Check().message().find("max_features"), std::string::npos);
  o = FeatureOptions();
  o.max_image_size = 8;
  EXPECT_NE(o.Check().message().find("max_image_size"), std::string::npos);
  o = FeatureOptions();
  o.type = static_cast<FeatureType>(9);
  EXPECT_FALSE(o.Check().ok());
  // ExtractFeatures checks the options before touching the file.
  o.type = FeatureType::kSift;
  o.max_features = -1;
  auto f = ExtractFeatures("/nonexistent.png", o);
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kInvalidArgument);
}

// Blob centres are known exactly: the keypoint nearest to each blob must sit
// on it in COLMAP's convention. This catches a half-pixel convention error
// (0.5 px) and OpenCV 4.6 SIFT's 0.25 px upsampling offset if uncorrected.
TEST(Extraction, BlobsAreFoundAtTheirCentres) {
  TempDir dir;
  const int w = 800, h = 600;
  const std::vector<Blob> blobs = GridBlobs(w, h, 60, 7);
  const std::string path = Save(dir, "blobs.png", RenderBlobs(w, h, blobs));
  for (FeatureType type :
       {FeatureType::kSift, FeatureType::kAkaze, FeatureType::kOrb}) {
    SCOPED_TRACE(FeatureTypeName(type));
    auto f = ExtractFeatures(path, Options(type));
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    EXPECT_EQ(f->image_width, static_cast<uint32_t>(w));
    EXPECT_EQ(f->image_height, static_cast<uint32_t>(h));
    std::vector<double> dx, dy;
    for (const Blob& b : blobs) {
      double best = 1e9;
      const Keypoint* nearest = nullptr;
      for (const Keypoint& k : f->keypoints) {
        const double d = std::hypot(k.x - b.x, k.y - b.y);
        if (d < best) {
          best = d;
          nearest = &k;
        }
      }
      if (best < 2.0) {
        dx.push_back(nearest->x - b.x);
        dy.push_back(nearest->y - b.y);
      }
    }
    // SIFT and AKAZE find most blobs; ORB's FAST finds fewer.
    EXPECT_GT(dx.size(),
              blobs.size() * (type == FeatureType::kOrb ? 6 : 8) / 10);
    // SIFT and AKAZE interpolate to sub-pixel positions; ORB's FAST corners
    // are whole pixels of its pyramid level.
    const double tolerance = type == FeatureType::kOrb ? 0.25 : 0.08;
    EXPECT_LT(std::abs(Median(dx)), tolerance);
    EXPECT_LT(std::abs(Median(dy)), tolerance);
  }
}

// Nearest-neighbour offsets between keypoints `a` and keypoints `b` mapped
// by `scale` (b in a coarser copy), for keypoints of similar scale.
struct Offsets {
  std::vector<double> dx, dy, dist;
};
Offsets Compare(const FeatureSet& a, const FeatureSet& b, double scale) {
  Offsets o;
  for (const Keypoint& kb : b.keypoints) {
    const double bx = kb.x * scale, by = kb.y * scale, bs = kb.scale * scale;
    double best = 1e9;
    const Keypoint* nearest = nullptr;
    for (const Keypoint& ka : a.keypoints) {
      if (ka.scale < 0.8 * bs || ka.scale > 1.25 * bs) continue;
      const double d = std::hypot(ka.x - bx, ka.y - by);
      if (d < best) {
        best = d;
        nearest = &ka;
      }
    }
    if (nearest != nullptr && best < 3.0) {
      o.dx.push_back(nearest->x - bx);
      o.dy.push_back(nearest->y - by);
      o.dist.push_back(best);
    }
  }
  return o;
}

// The detection image of a 2x larger copy downscaled by max_image_size is the
// same as detecting on a copy downscaled by us, so the keypoints must map to
// exactly twice the coordinates: (x_cv + 0.5) * 2 against (x_cv + 0.5).
TEST(Extraction, DownscaledDetectionMapsExactlyToOriginalPixels) {
  TempDir dir;
  const cv::Mat big = RenderBlobs(1600, 1200, GridBlobs(1600, 1200, 90, 3));
  cv::Mat small;
  cv::resize(big, small, cv::Size(800, 600), 0, 0, cv::INTER_AREA);
  const std::string big_path = Save(dir, "big.png", big);
  const std::string small_path = Save(dir, "small.png", small);
  for (FeatureType type :
       {FeatureType::kSift, FeatureType::kOrb, FeatureType::kAkaze}) {
    SCOPED_TRACE(FeatureTypeName(type));
    auto a = ExtractFeatures(big_path, Options(type, 8192, 800));
    auto b = ExtractFeatures(small_path, Options(type, 8192, 800));
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->image_width, 1600u);
    EXPECT_EQ(a->image_height, 1200u);
    ASSERT_EQ(a->size(), b->size());
    ASSERT_GT(a->size(), 50u);
    for (size_t i = 0; i < a->size(); ++i) {
      ASSERT_NEAR(a->keypoints[i].x, 2 * b->keypoints[i].x, 1e-3) << i;
      ASSERT_NEAR(a->keypoints[i].y, 2 * b->keypoints[i].y, 1e-3) << i;
      ASSERT_NEAR(a->keypoints[i].scale, 2 * b->keypoints[i].scale, 1e-3) << i;
    }
    EXPECT_TRUE(a->descriptors == b->descriptors);
  }
}

// An image and its exact 2x downscaled copy (each output pixel the mean of a
// 2x2 block), both detected at full size: the same features must land on the
// same original pixels. Under COLMAP's convention x_big = 2 x_small; a
// half-pixel convention error would shift them by 0.5 px, SIFT's uncorrected
// upsampling offset by 0.25 px.
TEST(Extraction, ImageAndItsHalfSizeCopyAgreeInOriginalPixels) {
  TempDir dir;
  const cv::Mat big = cv::imread(kEmbedded + "/0000.jpg", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(big.empty()) << kEmbedded + "/0000.jpg";
  cv::Mat small;
  cv::resize(big, small, cv::Size(big.cols / 2, big.rows / 2), 0, 0,
             cv::INTER_AREA);
  const std::string big_path = Save(dir, "big.png", big);
  const std::string small_path = Save(dir, "small.png", small);
  for (FeatureType type :
       {FeatureType::kSift, FeatureType::kAkaze, FeatureType::kOrb}) {
    SCOPED_TRACE(FeatureTypeName(type));
    auto a = ExtractFeatures(big_path, Options(type, 4000));
    auto b = ExtractFeatures(small_path, Options(type, 2000));
    ASSERT_TRUE(a.ok() && b.ok());
    const Offsets o = Compare(*a, *b, 2.0);
    ASSERT_GT(o.dist.size(), 300u);
    const double mdx = Median(o.dx), mdy = Median(o.dy), md = Median(o.dist);
    std::printf(
        "[ %s ] %zu repeated keypoints: median offset (%.3f, %.3f) px, median "
        "distance %.3f px\n",
        FeatureTypeName(type), o.dist.size(), mdx, mdy, md);
    // ORB's FAST corners are whole pixels of its pyramid levels (1.2^k px).
    EXPECT_LT(md, type == FeatureType::kOrb ? 1.5 : 1.0);
    const double tolerance = type == FeatureType::kOrb ? 0.3 : 0.15;
    EXPECT_LT(std::abs(mdx), tolerance);
    EXPECT_LT(std::abs(mdy), tolerance);
  }
}

// Texture in all four quadrants, but much stronger (and denser) in the top
// left: the strongest-by-response keypoints would all be there; the grid
// selection must still cover every quadrant.
TEST_P(PerType, MaxFeaturesIsExactAndSpread) {
  TempDir dir;
  const int w = 1200, h = 900;
  cv::Mat noise(h, w, CV_8U);
  cv::RNG rng(5);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
  cv::Mat image(h, w, CV_8U);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const bool strong = x < w / 2 && y < h / 2;
      const double v = noise.at<uint8_t>(y, x) - 128.0;
      image.at<uint8_t>(y, x) =
          cv::saturate_cast<uint8_t>(128 + v * (strong ? 6.0 : 2.0));
    }
  }
  const std::string path = Save(dir, "quadrants.png", image);
  FeatureOptions spread = Options(GetParam(), 1000000);
  spread.selection = FeatureSelection::kScaleSpread;
  auto all = ExtractFeatures(path, spread);
  ASSERT_TRUE(all.ok()) << all.status().ToString();
  ASSERT_GT(all->size(), 1000u);
  spread.max_features = 400;
  auto few = ExtractFeatures(path, spread);
  ASSERT_TRUE(few.ok());
  // 400 locations; SIFT gives up to 2 features (orientations) per location.
  ASSERT_EQ(Locations(*few).size(), 400u);
  if (IsBinaryDescriptor(GetParam())) {
    ASSERT_EQ(few->size(), 400u);
  } else {
    ASSERT_LE(few->size(), 800u);
  }
  ASSERT_EQ(few->descriptors.rows(), static_cast<Eigen::Index>(few->size()));
  ASSERT_EQ(static_cast<size_t>(few->descriptors.cols()),
            DescriptorBytes(GetParam()));
  int quadrant[4] = {0, 0, 0, 0};
  for (const Keypoint& k : few->keypoints) {
    ASSERT_GE(k.x, 0);
    ASSERT_LE(k.x, w);
    ASSERT_GE(k.y, 0);
    ASSERT_LE(k.y, h);
    ++quadrant[(k.x >= w / 2 ? 1 : 0) + (k.y >= h / 2 ? 2 : 0)];
  }
  for (int q = 0; q < 4; ++q) EXPECT_GE(quadrant[q], 60) << "quadrant " << q;
  // The strongest 400 would be concentrated in the top-left quadrant.
  std::vector<float> responses;
  for (const Keypoint& k : all->keypoints) responses.push_back(k.response);
  std::sort(responses.rbegin(), responses.rend());
  int strongest_outside = 0;
  for (const Keypoint& k : all->keypoints) {
    if (k.response >= responses[399] && (k.x >= w / 2 || k.y >= h / 2))
      ++strongest_outside;
  }
  EXPECT_LT(strongest_outside, 100);
  // Asking for more than there are returns them all.
  spread.max_features = static_cast<int>(all->size()) + 10;
  auto more = ExtractFeatures(path, spread);
  ASSERT_TRUE(more.ok());
  EXPECT_EQ(more->size(), all->size());
}

// kScale keeps exactly the max_features largest-scale locations (the whole
// ranking, not a round-robin over parts of the image).
TEST_P(PerType, ScaleSelectionKeepsTheLargestLocations) {
  FeatureOptions o = Options(GetParam(), 1000000);
  o.selection = FeatureSelection::kScale;
  auto all = ExtractFeatures(kEmbedded + "/0001.jpg", o);
  o.max_features = 500;
  auto few = ExtractFeatures(kEmbedded + "/0001.jpg", o);
  ASSERT_TRUE(all.ok() && few.ok()) << all.status().ToString();
  const auto all_locations = Locations(*all);
  const auto few_locations = Locations(*few);
  ASSERT_GT(all_locations.size(), 1000u);
  ASSERT_EQ(few_locations.size(), 500u);
  std::vector<float> all_scales, few_scales;
  for (const auto& [key, n] : all_locations) all_scales.push_back(std::get<2>(key));
  for (const auto& [key, n] : few_locations) {
    few_scales.push_back(std::get<2>(key));
    ASSERT_EQ(all_locations.count(key), 1u);
    ASSERT_EQ(all_locations.at(key), n);
  }
  std::sort(all_scales.rbegin(), all_scales.rend());
  std::sort(few_scales.rbegin(), few_scales.rend());
  all_scales.resize(few_scales.size());
  EXPECT_EQ(few_scales, all_scales);
}

// kScaleLevels (the default, COLMAP's rule) keeps whole DoG levels from the
// coarsest: at least max_features locations, and every location coarser than
// the finest kept one. A keypoint's scale is within half a layer (2^(1/6))
// of its level's, so each location larger than the smallest kept scale is in
// a kept level. SIFT gives at most max_orientations features per location.
TEST(Extraction, ScaleLevelsKeepWholeLevelsAndTwoOrientations) {
  const std::string path = kEmbedded + "/0001.jpg";
  FeatureOptions o = Options(FeatureType::kSift, 1000000);
  ASSERT_EQ(o.selection, FeatureSelection::kScaleLevels);
  o.selection = FeatureSelection::kScale;
  auto all = ExtractFeatures(path, o);
  o.selection = FeatureSelection::kScaleLevels;
  o.max_features = 1000;
  auto levels = ExtractFeatures(path, o);
  o.max_orientations = 1;
  auto single = ExtractFeatures(path, o);
  ASSERT_TRUE(all.ok() && levels.ok() && single.ok()) << all.status().ToString();
  const auto all_locations = Locations(*all);
  const auto kept = Locations(*levels);
  EXPECT_GE(kept.size(), 1000u);
  EXPECT_LT(kept.size(), all_locations.size());
  float smallest = std::numeric_limits<float>::max();
  int repeated = 0;
  for (const auto& [key, n] : kept) {
    smallest = std::min(smallest, std::get<2>(key));
    EXPECT_LE(n, 2);
    repeated += n > 1;
  }
  EXPECT_GT(repeated, 0) << "no location with two orientations";
  for (const auto& [key, n] : all_locations) {
    if (std::get<2>(key) > smallest) {
      ASSERT_EQ(kept.count(key), 1u) << "a location of scale " << std::get<2>(key)
                                     << " was dropped, the smallest kept is " << smallest;
    }
  }
  const auto single_locations = Locations(*single);
  EXPECT_EQ(single_locations.size(), kept.size());
  EXPECT_EQ(single->size(), single_locations.size());
  FeatureOptions bad = o;
  bad.max_orientations = 0;
  EXPECT_NE(bad.Check().message().find("max_orientations"), std::string::npos);
}

TEST_P(PerType, Deterministic) {
  TempDir dir;
  const std::string path = Save(
      dir, "blobs.png", RenderBlobs(640, 480, GridBlobs(640, 480, 40, 11)));
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  auto a = ExtractFeatures(path, Options(GetParam(), 300));
  cv::setNumThreads(2);
  auto b = ExtractFeatures(path, Options(GetParam(), 300));
  auto c = ExtractFeatures(path, Options(GetParam(), 300));
  cv::setNumThreads(threads);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  ASSERT_GT(a->size(), 100u);
  ExpectIdentical(*a, *b);
  ExpectIdentical(*b, *c);
}

// SIFT rows are unit vectors times 512; RootSIFT of the same keypoints is the
// square root of the L1-normalised SIFT vector, quantised the same way.
TEST(Extraction, SiftAndRootSiftQuantisation) {
  const std::string path = kEmbedded + "/0001.jpg";
  auto sift = ExtractFeatures(path, Options(FeatureType::kSift, 2000));
  auto root = ExtractFeatures(path, Options(FeatureType::kRootSift, 2000));
  ASSERT_TRUE(sift.ok() && root.ok()) << sift.status().ToString();
  ASSERT_GE(sift->size(), 2000u);
  ASSERT_EQ(root->size(), sift->size());
  int checked = 0;
  for (size_t i = 0; i < sift->size(); ++i) {
    ASSERT_EQ(sift->keypoints[i].x, root->keypoints[i].x);
    ASSERT_EQ(sift->keypoints[i].y, root->keypoints[i].y);
    const auto s =
        sift->descriptors.row(static_cast<Eigen::Index>(i)).cast<double>();
    const auto r =
        root->descriptors.row(static_cast<Eigen::Index>(i)).cast<double>();
    EXPECT_NEAR(s.norm(), 512, 12) << i;
    EXPECT_NEAR(r.norm(), 512, 12) << i;
    const double l1 = s.sum();
    for (int k = 0; k < 128; ++k) {
      const double expected =
          std::min(255.0, std::round(512 * std::sqrt(s(k) / l1)));
      // The SIFT input is itself quantised, so allow one step.
      ASSERT_NEAR(r(k), expected, 1.0) << i << " " << k;
    }
    ++checked;
  }
  EXPECT_GE(checked, 2000);
}

// sift_octaves keeps the first octaves of the pyramid only: with 2 (the
// upsampled one and the original resolution) every keypoint's sigma is at
// most 1.6 * 2^(0 + 3.5/3) = 3.59 px (the last layer of octave 0 plus the
// half-layer subpixel refinement); without it, coarser keypoints exist.
TEST(Extraction, SiftOctavesDropsTheCoarseOctaves) {
  const std::string path = kEmbedded + "/0001.jpg";
  FeatureOptions all = Options(FeatureType::kSift, 1000000);
  FeatureOptions two = all;
  two.sift_octaves = 2;
  auto a = ExtractFeatures(path, all);
  auto b = ExtractFeatures(path, two);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status().ToString();
  ASSERT_GT(b->size(), 100u);
  EXPECT_LT(b->size(), a->size());
  float max_a = 0, max_b = 0;
  for (const auto& k : a->keypoints) max_a = std::max(max_a, k.scale);
  for (const auto& k : b->keypoints) max_b = std::max(max_b, k.scale);
  EXPECT_LE(max_b, 3.6f);
  EXPECT_GT(max_a, 3.6f);
  FeatureOptions bad = all;
  bad.sift_octaves = -1;
  EXPECT_NE(bad.Check().message().find("sift_octaves"), std::string::npos);
}

TEST(BadInput, MissingFile) {
  auto f = ExtractFeatures("/nonexistent/dir/image.jpg", FeatureOptions());
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kNotFound);
  EXPECT_NE(f.status().message().find("/nonexistent/dir/image.jpg"),
            std::string::npos);
}

TEST(BadInput, FolderInsteadOfFile) {
  TempDir dir;
  auto f = ExtractFeatures(dir.Sub(""), FeatureOptions());
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.status().message().find(dir.Sub("")), std::string::npos);
}

TEST(BadInput, EmptyAndGarbageFiles) {
  TempDir dir;
  std::string garbage(20000, '\0');
  for (size_t i = 0; i < garbage.size(); ++i)
    garbage[i] = static_cast<char>((i * 7919 + 13) % 251);
  // A JPEG start-of-image marker and a few real header bytes, then garbage.
  const std::string real = Slurp(kEmbedded + "/0000.jpg");
  ASSERT_GT(real.size(), 1000u);
  const struct {
    const char* name;
    std::string bytes;
  } cases[] = {{"empty.jpg", ""},
               {"garbage.jpg", garbage},
               {"header_then_garbage.jpg", real.substr(0, 600) + garbage},
               {"text.png", "not a png at all\n"}};
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string path = dir.Sub(c.name);
    Spit(path, c.bytes);
    auto f = ExtractFeatures(path, FeatureOptions());
    ASSERT_FALSE(f.ok());
    EXPECT_EQ(f.status().code(), StatusCode::kParseError);
    EXPECT_NE(f.status().message().find(path), std::string::npos)
        << f.status().message();
  }
}

// OpenCV's JPEG decoder (libjpeg) decodes a truncated file: the missing rows
// come out grey and it warns on stderr. So a truncated JPEG gives features
// from the part that is there, at the size in the header, and no error.
TEST(BadInput, TruncatedJpegDecodesThePartThatIsThere) {
  TempDir dir;
  const std::string real = Slurp(kEmbedded + "/0000.jpg");
  const std::string path = dir.Sub("truncated.jpg");
  Spit(path, real.substr(0, real.size() / 2));
  auto full = ExtractFeatures(kEmbedded + "/0000.jpg",
                              Options(FeatureType::kSift, 100000));
  auto half = ExtractFeatures(path, Options(FeatureType::kSift, 100000));
  ASSERT_TRUE(full.ok());
  ASSERT_TRUE(half.ok()) << half.status().ToString();
  EXPECT_EQ(half->image_width, 1536u);
  EXPECT_EQ(half->image_height, 1024u);
  EXPECT_GT(half->size(), 100u);
  EXPECT_LT(half->size(), full->size());
  // Nothing is found in the grey bottom part (allowing the boundary).
  float max_y = 0;
  for (const Keypoint& k : half->keypoints) max_y = std::max(max_y, k.y);
  EXPECT_LT(max_y, 1024 - 20);
}

TEST_P(PerType, OnePixelAndBlankImagesGiveNoFeatures) {
  TempDir dir;
  const std::string one =
      Save(dir, "one.png", cv::Mat(1, 1, CV_8U, cv::Scalar(200)));
  const std::string blank = Save(
      dir, "blank.png", cv::Mat(480, 640, CV_8UC3, cv::Scalar(90, 120, 30)));
  const std::string thin =
      Save(dir, "thin.png", RenderBlobs(400, 10, GridBlobs(400, 10, 10, 1)));
  for (const std::string& path : {one, blank, thin}) {
    SCOPED_TRACE(path);
    auto f = ExtractFeatures(path, Options(GetParam()));
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    EXPECT_EQ(f->size(), 0u);
    EXPECT_EQ(f->descriptors.rows(), 0);
    EXPECT_EQ(f->type, GetParam());
  }
  auto f = ExtractFeatures(one, Options(GetParam()));
  EXPECT_EQ(f->image_width, 1u);
  EXPECT_EQ(f->image_height, 1u);
}

// 16-bit, alpha and colour versions of a grey image decode to the same 8-bit
// grey pixels, so they give identical features.
TEST_P(PerType, SixteenBitAlphaAndGreyPngsAgree) {
  TempDir dir;
  const cv::Mat grey = RenderBlobs(640, 480, GridBlobs(640, 480, 40, 21));
  cv::Mat grey16;
  grey.convertTo(grey16, CV_16U, 256.0);  // scaled back by 1/256 exactly
  grey16 += cv::Scalar(100);  // low bits that the 1/256 scaling rounds away
  cv::Mat bgr, bgra;
  cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  cv::cvtColor(grey, bgra, cv::COLOR_GRAY2BGRA);
  std::vector<cv::Mat> channels;
  cv::split(bgra, channels);
  cv::RNG rng(3);
  rng.fill(channels[3], cv::RNG::UNIFORM, 0, 256);  // alpha is ignored
  cv::merge(channels, bgra);
  cv::Mat bgr16;
  cv::cvtColor(grey16, bgr16, cv::COLOR_GRAY2BGR);

  const std::string grey_path = Save(dir, "grey.png", grey);
  auto reference = ExtractFeatures(grey_path, Options(GetParam()));
  ASSERT_TRUE(reference.ok()) << reference.status().ToString();
  ASSERT_GT(reference->size(), 50u);
  const std::vector<std::pair<std::string, cv::Mat>> variants = {
      {"grey16.png", grey16},
      {"rgb.png", bgr},
      {"rgba.png", bgra},
      {"rgb16.png", bgr16}};
  for (const auto& [name, image] : variants) {
    SCOPED_TRACE(name);
    const std::string path = Save(dir, name, image);
    // Check what the file holds, so that the test covers what it says.
    const cv::Mat back = cv::imread(path, cv::IMREAD_UNCHANGED);
    ASSERT_EQ(back.channels(), image.channels());
    ASSERT_EQ(back.depth(), image.depth());
    auto f = ExtractFeatures(path, Options(GetParam()));
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    ExpectIdentical(*reference, *f);
  }
}

TEST(Extraction, ColourJpegAndItsGreyVersionGiveIdenticalFeatures) {
  TempDir dir;
  const std::string colour = kEmbedded + "/0002.jpg";
  const cv::Mat bgr = cv::imread(colour, cv::IMREAD_COLOR);
  ASSERT_FALSE(bgr.empty());
  cv::Mat grey;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  const std::string grey_path = Save(dir, "grey.png", grey);
  auto a = ExtractFeatures(colour, Options(FeatureType::kSift, 1000));
  auto b = ExtractFeatures(grey_path, Options(FeatureType::kSift, 1000));
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->image_width, 1536u);
  ExpectIdentical(*a, *b);
}

TEST(MemoryEstimate, GrowsWithSizeAndIsBoundedByMaxImageSize) {
  const FeatureOptions sift = Options(FeatureType::kSift);
  const size_t e_small = EstimateExtractionMemory(1536, 1024, sift);
  const size_t e_full = EstimateExtractionMemory(3072, 2048, sift);
  EXPECT_GT(e_full, 3 * e_small);
  // The detection size is capped: a 6144x4096 image costs its decoding and
  // the detection at 3200x2133.
  const size_t e_huge = EstimateExtractionMemory(6144, 4096, sift);
  EXPECT_LT(e_huge, e_full * 2);
  EXPECT_GT(e_huge, e_full);
  // The SIFT scale space (doubled image, 6 Gaussian + 5 DoG float layers per
  // octave) is at least 11 * 4 * 4 bytes per detection pixel.
  EXPECT_GT(e_full, size_t{176} * 3072 * 2048);
  EXPECT_GT(EstimateExtractionMemory(3072, 2048, Options(FeatureType::kAkaze)),
            EstimateExtractionMemory(3072, 2048, Options(FeatureType::kOrb)));
  EXPECT_GT(EstimateExtractionMemory(1, 1, sift), 0u);
}

}  // namespace
}  // namespace percept::features
