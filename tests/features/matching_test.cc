// Tests for descriptor matching (ratio test, mutual check, empty sets,
// binary descriptors on a rotated image, thread safety and determinism) and
// for pair selection and pair lists.
#include "test_util.h"
#include "percept/features/matching.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "percept/features/features.h"

namespace percept::features {
namespace {

namespace fs = std::filesystem;
using Pairs = std::vector<std::pair<uint32_t, uint32_t>>;

const std::string kEmbedded =
    PERCEPT_SOURCE_DIR "/datasets/herz-jesus-p8/images";

class TempDir : public test::TempDir {
 public:
  TempDir() : test::TempDir("percept_matching_test") {}
};

using test::Spit;

// A feature set with the given descriptor rows (keypoints at the origin).
FeatureSet Rows(FeatureType type, const std::vector<std::vector<int>>& rows) {
  FeatureSet f;
  f.type = type;
  const auto bytes = static_cast<Eigen::Index>(DescriptorBytes(type));
  f.descriptors.setZero(static_cast<Eigen::Index>(rows.size()), bytes);
  for (size_t r = 0; r < rows.size(); ++r) {
    f.keypoints.push_back({});
    for (size_t c = 0; c < rows[r].size(); ++c) {
      f.descriptors(static_cast<Eigen::Index>(r),
                    static_cast<Eigen::Index>(c)) =
          static_cast<uint8_t>(rows[r][c]);
    }
  }
  return f;
}

MatchOptions Ratio(double ratio, bool cross_check = false) {
  MatchOptions o;
  o.ratio = ratio;
  o.cross_check = cross_check;
  return o;
}

std::vector<std::pair<uint32_t, uint32_t>> AsPairs(
    const std::vector<Match>& m) {
  std::vector<std::pair<uint32_t, uint32_t>> out;
  for (const Match& x : m) out.emplace_back(x.idx1, x.idx2);
  return out;
}

TEST(MatchOptions, Check) {
  EXPECT_TRUE(MatchOptions().Check().ok());
  EXPECT_FALSE(Ratio(0).Check().ok());
  EXPECT_FALSE(Ratio(1.5).Check().ok());
  EXPECT_NE(Ratio(-1).Check().message().find("ratio"), std::string::npos);
  MatchOptions o;
  o.flann_trees = 0;
  EXPECT_NE(o.Check().message().find("flann_trees"), std::string::npos);
  o = MatchOptions();
  o.flann_checks = 0;
  EXPECT_NE(o.Check().message().find("flann_checks"), std::string::npos);
}

// Hand-made descriptors with known distances: the ratio test is on L2 (not
// squared) distances, so ratio 0.8 separates distances 30 vs 40 (0.75) and
// rejects 30 vs 36 (0.83); squared it would be 0.56 and 0.69.
TEST(Matching, RatioTestOnL2Distances) {
  for (FeatureType type : {FeatureType::kSift, FeatureType::kRootSift}) {
    SCOPED_TRACE(FeatureTypeName(type));
    const FeatureSet f1 = Rows(type, {{100}, {0, 100}});
    // For row 0 of f1: distance 30 to row 0 and 40 to row 1 (passes at 0.8);
    // for row 1: 30 to row 2 and 36 to row 3 (fails at 0.8, passes at 0.85).
    const FeatureSet f2 =
        Rows(type, {{130}, {100, 0, 40}, {0, 130}, {0, 100, 36}});
    EXPECT_EQ(AsPairs(MatchFeatures(f1, f2, Ratio(0.8))), (Pairs{{0, 0}}));
    EXPECT_EQ(AsPairs(MatchFeatures(f1, f2, Ratio(0.85))),
              (Pairs{{0, 0}, {1, 2}}));
    EXPECT_EQ(AsPairs(MatchFeatures(f1, f2, Ratio(0.7))), (Pairs{}));
  }
}

TEST(Matching, RatioTestOnHammingDistances) {
  for (FeatureType type : {FeatureType::kOrb, FeatureType::kAkaze}) {
    SCOPED_TRACE(FeatureTypeName(type));
    // Row 0 of f1 = 0x0f: 0x0e at distance 1, 0xf0 at distance 8; row 1 =
    // 0xff: 0xfe and 0x7f both at distance 1 (ambiguous).
    const FeatureSet f1 = Rows(type, {{0x0f}, {0xff, 0xff}});
    const FeatureSet f2 =
        Rows(type, {{0x0e}, {0xf0}, {0xfe, 0xff}, {0x7f, 0xff}});
    EXPECT_EQ(AsPairs(MatchFeatures(f1, f2, Ratio(0.8))), (Pairs{{0, 0}}));
    EXPECT_EQ(AsPairs(MatchFeatures(f1, f2, Ratio(1.0))), (Pairs{{0, 0}}));
  }
}

// Rows 0 and 1 of f1 both have row 0 of f2 as their nearest neighbour, which
// is nearest to row 1: the mutual check keeps only (1, 0).
TEST(Matching, CrossCheckKeepsMutualNearestNeighbours) {
  for (FeatureType type : {FeatureType::kSift, FeatureType::kAkaze}) {
    SCOPED_TRACE(FeatureTypeName(type));
    const bool binary = IsBinaryDescriptor(type);
    const FeatureSet f1 = binary ? Rows(type, {{0x03}, {0x01}, {0, 0, 0xff}})
                                 : Rows(type, {{20}, {10}, {0, 0, 200}});
    const FeatureSet f2 =
        binary
            ? Rows(type,
                   {{0x00}, {0, 0xff, 0xff}, {0, 0, 0xfe}, {0xff, 0xff, 0xff}})
            : Rows(type, {{0}, {0, 200, 200}, {0, 0, 198}, {200, 200, 200}});
    EXPECT_EQ(AsPairs(MatchFeatures(f1, f2, Ratio(0.8))),
              (Pairs{{0, 0}, {1, 0}, {2, 2}}));
    EXPECT_EQ(AsPairs(MatchFeatures(f1, f2, Ratio(0.8, true))),
              (Pairs{{1, 0}, {2, 2}}));
  }
}

TEST(Matching, EmptyAndTinySets) {
  for (FeatureType type : {FeatureType::kSift, FeatureType::kOrb}) {
    SCOPED_TRACE(FeatureTypeName(type));
    FeatureSet empty;
    empty.type = type;
    const FeatureSet one = Rows(type, {{1, 2, 3}});
    const FeatureSet two = Rows(type, {{1, 2, 3}, {200}});
    for (bool cc : {false, true}) {
      EXPECT_TRUE(MatchFeatures(empty, empty, Ratio(0.8, cc)).empty());
      EXPECT_TRUE(MatchFeatures(empty, two, Ratio(0.8, cc)).empty());
      EXPECT_TRUE(MatchFeatures(two, empty, Ratio(0.8, cc)).empty());
      // One candidate gives no second neighbour for the ratio test.
      EXPECT_TRUE(MatchFeatures(two, one, Ratio(0.8, cc)).empty());
      EXPECT_EQ(AsPairs(MatchFeatures(one, two, Ratio(0.8, cc))),
                (Pairs{{0, 0}}));
    }
  }
}

TEST(Matching, MisuseThrows) {
  const FeatureSet a = Rows(FeatureType::kSift, {{1}, {2}, {3}});
  const FeatureSet b = Rows(FeatureType::kSift, {{1}, {2}});
  const FeatureSet orb = Rows(FeatureType::kOrb, {{1}, {2}});
  const DescriptorIndex ia = DescriptorIndex::Build(a, MatchOptions());
  const DescriptorIndex ib = DescriptorIndex::Build(b, MatchOptions());
  const DescriptorIndex none;
  EXPECT_THROW(MatchFeatures(a, ib, b, ib, MatchOptions()),
               std::invalid_argument);
  EXPECT_THROW(MatchFeatures(a, none, b, ib, MatchOptions()),
               std::invalid_argument);
  EXPECT_THROW(MatchFeatures(a, orb, MatchOptions()), std::invalid_argument);
  EXPECT_THROW(MatchFeatures(a, ia, b, ib, Ratio(2)), std::invalid_argument);
  EXPECT_NO_THROW(MatchFeatures(a, ia, b, ib, MatchOptions()));
  // Moving an index keeps it usable.
  DescriptorIndex moved = DescriptorIndex::Build(a, MatchOptions());
  DescriptorIndex target;
  target = std::move(moved);
  EXPECT_NO_THROW(MatchFeatures(a, target, b, ib, MatchOptions()));
}

// A real image and its copy rotated by 30 degrees about the centre: matches
// must agree with the known rotation.
class RotatedCopy : public ::testing::TestWithParam<FeatureType> {};
INSTANTIATE_TEST_SUITE_P(
    AllTypes, RotatedCopy,
    ::testing::Values(FeatureType::kSift, FeatureType::kRootSift,
                      FeatureType::kOrb, FeatureType::kAkaze),
    [](const auto& info) { return std::string(FeatureTypeName(info.param)); });

TEST_P(RotatedCopy, MatchesFollowTheRotation) {
  TempDir dir;
  const cv::Mat image =
      cv::imread(kEmbedded + "/0003.jpg", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(image.empty()) << kEmbedded + "/0003.jpg";
  // OpenCV's convention: pixel centres at integers; forward map p' = M p.
  const cv::Point2f centre(image.cols / 2.0f, image.rows / 2.0f);
  const cv::Mat m = cv::getRotationMatrix2D(centre, 30.0, 1.0);
  cv::Mat rotated;
  cv::warpAffine(image, rotated, m, image.size(), cv::INTER_LINEAR,
                 cv::BORDER_CONSTANT, cv::Scalar(0));
  const std::string p1 = dir.Sub("a.png"), p2 = dir.Sub("b.png");
  ASSERT_TRUE(cv::imwrite(p1, image));
  ASSERT_TRUE(cv::imwrite(p2, rotated));
  FeatureOptions fo;
  fo.type = GetParam();
  fo.max_features = 4000;
  auto f1 = ExtractFeatures(p1, fo);
  auto f2 = ExtractFeatures(p2, fo);
  ASSERT_TRUE(f1.ok() && f2.ok());
  ASSERT_GT(f1->size(), 1000u);
  ASSERT_GT(f2->size(), 1000u);
  EXPECT_EQ(static_cast<size_t>(f1->descriptors.cols()),
            DescriptorBytes(GetParam()));
  for (bool cc : {false, true}) {
    const std::vector<Match> matches = MatchFeatures(*f1, *f2, Ratio(0.8, cc));
    int good = 0;
    for (const Match& x : matches) {
      const Keypoint& a = f1->keypoints[x.idx1];
      const Keypoint& b = f2->keypoints[x.idx2];
      // COLMAP coordinates to OpenCV's, rotate, and back.
      const double u = a.x - 0.5, v = a.y - 0.5;
      const double ex = m.at<double>(0, 0) * u + m.at<double>(0, 1) * v +
                        m.at<double>(0, 2) + 0.5;
      const double ey = m.at<double>(1, 0) * u + m.at<double>(1, 1) * v +
                        m.at<double>(1, 2) + 0.5;
      if (std::hypot(b.x - ex, b.y - ey) < 3.0) ++good;
    }
    const double fraction =
        matches.empty() ? 0 : static_cast<double>(good) / matches.size();
    std::printf(
        "[ %s ] cross_check %d: %zu matches, %.1f%% within 3 px of the "
        "rotation\n",
        FeatureTypeName(GetParam()), cc, matches.size(), 100 * fraction);
    EXPECT_GT(matches.size(), 300u);
    EXPECT_GT(fraction, 0.8);
    for (size_t i = 1; i < matches.size(); ++i)
      ASSERT_LT(matches[i - 1].idx1, matches[i].idx1);
  }
}

// Pairs matched concurrently on shared indexes give exactly the serial
// results; rebuilding the indexes gives the same matches (seeded kd-trees).
TEST(Matching, ConcurrentMatchingOnSharedIndexesIsSafeAndDeterministic) {
  for (FeatureType type : {FeatureType::kSift, FeatureType::kOrb}) {
    SCOPED_TRACE(FeatureTypeName(type));
    FeatureOptions fo;
    fo.type = type;
    fo.max_features = 3000;
    std::vector<FeatureSet> sets;
    for (const char* name : {"0000.jpg", "0001.jpg", "0002.jpg", "0003.jpg"}) {
      auto f = ExtractFeatures(kEmbedded + "/" + name, fo);
      ASSERT_TRUE(f.ok()) << f.status().ToString();
      sets.push_back(std::move(*f));
    }
    const MatchOptions mo = Ratio(0.8, type == FeatureType::kOrb);
    std::vector<DescriptorIndex> indexes(sets.size());
    {
      // Indexes built concurrently too.
      std::vector<std::thread> builders;
      for (size_t i = 0; i < sets.size(); ++i) {
        builders.emplace_back(
            [&, i] { indexes[i] = DescriptorIndex::Build(sets[i], mo); });
      }
      for (std::thread& t : builders) t.join();
    }
    const Pairs pairs = ExhaustivePairs(static_cast<uint32_t>(sets.size()));
    std::vector<std::vector<Match>> serial;
    for (const auto& [i, j] : pairs) {
      serial.push_back(
          MatchFeatures(sets[i], indexes[i], sets[j], indexes[j], mo));
      ASSERT_GT(serial.back().size(), 50u);
    }
    // Same matches with indexes rebuilt serially.
    for (size_t k = 0; k < pairs.size(); ++k) {
      const auto [i, j] = pairs[k];
      EXPECT_EQ(AsPairs(MatchFeatures(sets[i], sets[j], mo)),
                AsPairs(serial[k]))
          << i << "-" << j;
    }
    constexpr int kThreads = 4, kRounds = 3;
    std::vector<std::vector<std::vector<Match>>> results(kThreads);
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        for (int r = 0; r < kRounds; ++r) {
          for (size_t k = 0; k < pairs.size(); ++k) {
            const size_t p = (k + static_cast<size_t>(t)) %
                             pairs.size();  // different pairs at once
            const auto [i, j] = pairs[p];
            results[static_cast<size_t>(t)].push_back(
                MatchFeatures(sets[i], indexes[i], sets[j], indexes[j], mo));
          }
        }
      });
    }
    for (std::thread& t : threads) t.join();
    for (int t = 0; t < kThreads; ++t) {
      ASSERT_EQ(results[static_cast<size_t>(t)].size(), pairs.size() * kRounds);
      for (size_t n = 0; n < results[static_cast<size_t>(t)].size(); ++n) {
        const size_t p =
            (n % pairs.size() + static_cast<size_t>(t)) % pairs.size();
        ASSERT_EQ(AsPairs(results[static_cast<size_t>(t)][n]),
                  AsPairs(serial[p]))
            << t << " " << n;
      }
    }
  }
}

TEST(Pairs, Exhaustive) {
  EXPECT_EQ(ExhaustivePairs(0), Pairs{});
  EXPECT_EQ(ExhaustivePairs(1), Pairs{});
  EXPECT_EQ(ExhaustivePairs(2), (Pairs{{0, 1}}));
  EXPECT_EQ(ExhaustivePairs(4),
            (Pairs{{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}}));
  EXPECT_EQ(ExhaustivePairs(100).size(), 4950u);
}

TEST(Pairs, Sequential) {
  EXPECT_EQ(SequentialPairs(5, 2),
            (Pairs{{0, 1}, {0, 2}, {1, 2}, {1, 3}, {2, 3}, {2, 4}, {3, 4}}));
  EXPECT_EQ(SequentialPairs(5, 1), (Pairs{{0, 1}, {1, 2}, {2, 3}, {3, 4}}));
  EXPECT_EQ(SequentialPairs(5, 0), Pairs{});
  EXPECT_EQ(SequentialPairs(0, 3), Pairs{});
  EXPECT_EQ(SequentialPairs(1, 3), Pairs{});
  EXPECT_EQ(SequentialPairs(4, 10), ExhaustivePairs(4));
  EXPECT_EQ(SequentialPairs(3, 0xffffffffu), ExhaustivePairs(3));
}

const std::vector<std::string> kNames = {"0000.jpg", "0001.jpg", "0002.jpg",
                                         "dir/img 3.png"};

TEST(PairList, ReadsNormalisesAndDeduplicates) {
  TempDir dir;
  const std::string path = dir.Sub("pairs.txt");
  Spit(path,
       "# pairs to match\n"
       "0000.jpg 0001.jpg\n"
       "\n"
       "   0002.jpg\t0000.jpg   # reversed, trailing comment\r\n"
       "0001.jpg 0000.jpg\n"  // duplicate of the first after normalisation
       "\t# indented comment\n"
       "0002.jpg 0001.jpg");  // no final newline
  auto pairs = ReadPairList(path, kNames);
  ASSERT_TRUE(pairs.ok()) << pairs.status().ToString();
  EXPECT_EQ(*pairs, (Pairs{{0, 1}, {0, 2}, {1, 2}}));
  Spit(path, "");
  EXPECT_EQ(*ReadPairList(path, kNames), Pairs{});
}

TEST(PairList, Errors) {
  TempDir dir;
  const std::string path = dir.Sub("pairs.txt");
  const struct {
    std::string text;
    std::string where;    // PATH:LINE:COL
    std::string message;  // part of the message
  } cases[] = {
      {"0000.jpg 0001.jpg\n0000.jpg 0003.jpg\n",
       ":2:10:", "unknown image name '0003.jpg' (did you mean '0000.jpg'?)"},
      {"0000.jpg quux\n", ":1:10:", "unknown image name 'quux'"},
      {"\n\n  0001.jpg\n", ":3:11:", "expected two image names"},
      {"0000.jpg 0001.jpg 0002.jpg\n", ":1:19:",
       "expected the end of the line after two image names, got '0002.jpg'"},
      {"0001.jpg 0001.jpg\n", ":1:10:", "with itself"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.text);
    Spit(path, c.text);
    auto pairs = ReadPairList(path, kNames);
    ASSERT_FALSE(pairs.ok());
    EXPECT_EQ(pairs.status().code(), StatusCode::kParseError);
    EXPECT_EQ(pairs.status().message().rfind(path + c.where, 0), 0u)
        << pairs.status().message();
    EXPECT_NE(pairs.status().message().find(c.message), std::string::npos)
        << pairs.status().message();
  }
  // A name that is not close to any gets no suggestion.
  Spit(path, "0000.jpg completely-different-name.tiff\n");
  EXPECT_EQ(ReadPairList(path, kNames).status().message().find("did you mean"),
            std::string::npos);

  auto missing = ReadPairList(dir.Sub("none.txt"), kNames);
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find(dir.Sub("none.txt")),
            std::string::npos);

  Spit(path, "0000.jpg 0001.jpg\n");
  auto dup = ReadPairList(path, {"a.jpg", "b.jpg", "a.jpg"});
  EXPECT_EQ(dup.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(dup.status().message().find("'a.jpg'"), std::string::npos);
}

}  // namespace
}  // namespace percept::features
