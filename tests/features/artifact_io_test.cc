// Tests for the features and matches artifacts: exact round trips, and a
// ParseError naming the file and the byte offset for every truncation, bad
// magic, unknown version, inconsistent descriptor size, huge count and
// trailing bytes.
#include "test_util.h"
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "percept/features/features.h"
#include "percept/features/matching.h"

namespace percept::features {
namespace {

namespace fs = std::filesystem;

class TempDir : public test::TempDir {
 public:
  TempDir() : test::TempDir("percept_artifact_io_test") {}
};

using test::Slurp;

using test::Spit;

void PutLE(std::string* s, size_t at, uint64_t v, int n) {
  for (int i = 0; i < n; ++i)
    (*s)[at + static_cast<size_t>(i)] =
        static_cast<char>((v >> (8 * i)) & 0xff);
}

FeatureSet RandomFeatures(FeatureType type, size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1000, 1000);
  FeatureSet f;
  f.type = type;
  f.image_width = 3072;
  f.image_height = 2048;
  for (size_t i = 0; i < n; ++i) {
    f.keypoints.push_back({u(rng), u(rng), u(rng), u(rng), u(rng)});
  }
  f.keypoints.front().x = -0.0f;  // the sign of zero survives
  f.keypoints.back().response = std::numeric_limits<float>::denorm_min();
  const auto bytes = static_cast<Eigen::Index>(DescriptorBytes(type));
  f.descriptors.resize(static_cast<Eigen::Index>(n), bytes);
  for (Eigen::Index r = 0; r < f.descriptors.rows(); ++r) {
    for (Eigen::Index c = 0; c < bytes; ++c)
      f.descriptors(r, c) = static_cast<uint8_t>(rng());
  }
  return f;
}

void ExpectBitIdentical(const FeatureSet& a, const FeatureSet& b) {
  ASSERT_EQ(a.type, b.type);
  ASSERT_EQ(a.image_width, b.image_width);
  ASSERT_EQ(a.image_height, b.image_height);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(std::memcmp(&a.keypoints[i], &b.keypoints[i], sizeof(Keypoint)),
              0)
        << i;
  }
  ASSERT_EQ(a.descriptors.rows(), b.descriptors.rows());
  if (a.size() > 0) {
    ASSERT_EQ(a.descriptors.cols(), b.descriptors.cols());
    EXPECT_TRUE(a.descriptors == b.descriptors);
  }
}

// The error is a ParseError naming the file, "byte N" and the file size.
void ExpectParseErrorAt(const Status& s, const std::string& path, size_t byte,
                        size_t file_size, const std::string& what = "") {
  EXPECT_EQ(s.code(), StatusCode::kParseError) << s.ToString();
  const std::string& m = s.message();
  EXPECT_EQ(m.rfind(path + ": byte " + std::to_string(byte) + ": ", 0), 0u)
      << m;
  EXPECT_NE(m.find("(file has " + std::to_string(file_size) + " bytes)"),
            std::string::npos)
      << m;
  if (!what.empty()) {
    EXPECT_NE(m.find(what), std::string::npos) << m;
  }
}

TEST(FeaturesFile, RoundTripsExactly) {
  TempDir dir;
  for (FeatureType type : {FeatureType::kSift, FeatureType::kRootSift,
                           FeatureType::kOrb, FeatureType::kAkaze}) {
    for (size_t n : {size_t{0}, size_t{1}, size_t{257}}) {
      SCOPED_TRACE(std::string(FeatureTypeName(type)) + " " +
                   std::to_string(n));
      FeatureSet f = n == 0 ? FeatureSet()
                            : RandomFeatures(type, n, static_cast<unsigned>(n));
      f.type = type;
      if (n == 0)
        f.descriptors.resize(0,
                             static_cast<Eigen::Index>(DescriptorBytes(type)));
      const std::string path = dir.Sub(std::string(FeatureTypeName(type)) +
                                       std::to_string(n) + ".pfeat");
      ASSERT_TRUE(WriteFeatures(f, path).ok());
      EXPECT_EQ(fs::file_size(path), 31 + n * (20 + DescriptorBytes(type)));
      auto back = ReadFeatures(path);
      ASSERT_TRUE(back.ok()) << back.status().ToString();
      ExpectBitIdentical(f, *back);
      EXPECT_EQ(static_cast<size_t>(back->descriptors.cols()),
                DescriptorBytes(type));
    }
  }
}

TEST(FeaturesFile, HeaderLayoutIsAsDocumented) {
  TempDir dir;
  const FeatureSet f = RandomFeatures(FeatureType::kOrb, 2, 1);
  const std::string path = dir.Sub("f.pfeat");
  ASSERT_TRUE(WriteFeatures(f, path).ok());
  const std::string s = Slurp(path);
  ASSERT_EQ(s.size(), 31u + 2 * (20 + 32));
  EXPECT_EQ(s.substr(0, 6), std::string("PFEAT\0", 6));
  EXPECT_EQ(s.substr(6, 4), std::string("\x01\0\0\0", 4));           // version
  EXPECT_EQ(s[10], '\x02');                                          // orb
  EXPECT_EQ(s.substr(11, 4), std::string("\x00\x0c\0\0", 4));        // 3072
  EXPECT_EQ(s.substr(15, 4), std::string("\x00\x08\0\0", 4));        // 2048
  EXPECT_EQ(s.substr(19, 8), std::string("\x02\0\0\0\0\0\0\0", 8));  // count
  EXPECT_EQ(s.substr(27, 4), std::string("\x20\0\0\0", 4));          // 32 bytes
  float x;
  std::memcpy(&x, s.data() + 31, 4);
  EXPECT_EQ(x, f.keypoints[0].x);
  EXPECT_EQ(static_cast<uint8_t>(s[31 + 40]), f.descriptors(0, 0));
}

TEST(FeaturesFile, WriteRejectsInconsistentDescriptors) {
  TempDir dir;
  FeatureSet f = RandomFeatures(FeatureType::kSift, 3, 2);
  f.descriptors.conservativeResize(2, 128);
  Status s = WriteFeatures(f, dir.Sub("bad.pfeat"));
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find(dir.Sub("bad.pfeat")), std::string::npos);
  f = RandomFeatures(FeatureType::kSift, 3, 2);
  f.type = FeatureType::kAkaze;  // 61 bytes expected
  EXPECT_FALSE(WriteFeatures(f, dir.Sub("bad.pfeat")).ok());
  EXPECT_FALSE(fs::exists(dir.Sub("bad.pfeat")));
}

TEST(FeaturesFile, EveryTruncationIsAParseError) {
  TempDir dir;
  const std::string good = dir.Sub("good.pfeat");
  ASSERT_TRUE(
      WriteFeatures(RandomFeatures(FeatureType::kAkaze, 3, 3), good).ok());
  const std::string bytes = Slurp(good);
  const std::string path = dir.Sub("cut.pfeat");
  for (size_t n = 0; n < bytes.size(); ++n) {
    SCOPED_TRACE(n);
    Spit(path, bytes.substr(0, n));
    auto f = ReadFeatures(path);
    ASSERT_FALSE(f.ok());
    EXPECT_EQ(f.status().code(), StatusCode::kParseError);
    EXPECT_NE(f.status().message().find(path + ": byte "), std::string::npos)
        << f.status().message();
    EXPECT_NE(
        f.status().message().find("(file has " + std::to_string(n) + " bytes)"),
        std::string::npos)
        << f.status().message();
  }
  // Specific places.
  Spit(path, bytes.substr(0, 8));
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 6, 8, "format version");
  Spit(path, bytes.substr(0, 20));
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 11, 20, "image size");
  Spit(path, bytes.substr(0, 31 + 20));  // one keypoint of three
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 19, 51,
                     "count of keypoints");
  Spit(path, bytes.substr(0, bytes.size() - 1));  // one descriptor byte missing
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 19, bytes.size() - 1,
                     "got 3");
}

TEST(FeaturesFile, CorruptHeadersAreParseErrors) {
  TempDir dir;
  const std::string good = dir.Sub("good.pfeat");
  ASSERT_TRUE(
      WriteFeatures(RandomFeatures(FeatureType::kSift, 4, 4), good).ok());
  const std::string bytes = Slurp(good);
  const std::string path = dir.Sub("bad.pfeat");

  std::string b = bytes;
  b[1] = 'X';
  Spit(path, b);
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 0, b.size(),
                     "expected the magic \"PFEAT\\x00\"");

  b = bytes;
  PutLE(&b, 6, 2, 4);
  Spit(path, b);
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 6, b.size(),
                     "expected format version 1, got 2");

  b = bytes;
  b[10] = 7;
  Spit(path, b);
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 10, b.size(),
                     "feature type");

  b = bytes;
  b[10] = 2;  // orb with 128-byte descriptors
  Spit(path, b);
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 27, b.size(),
                     "expected 32 descriptor bytes for orb features, got 128");

  b = bytes;
  PutLE(&b, 27, 64, 4);
  Spit(path, b);
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 27, b.size(), "got 64");

  // Huge counts are rejected before any allocation.
  for (uint64_t count :
       {uint64_t{5}, uint64_t{1} << 40, std::numeric_limits<uint64_t>::max()}) {
    b = bytes;
    PutLE(&b, 19, count, 8);
    Spit(path, b);
    ExpectParseErrorAt(ReadFeatures(path).status(), path, 19, b.size(),
                       "got " + std::to_string(count));
  }

  // A smaller count leaves bytes over; so does garbage at the end.
  b = bytes;
  PutLE(&b, 19, 3, 8);
  Spit(path, b);
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 31 + 3 * 148, b.size(),
                     "expected the end of the file");
  b = bytes + "junk";
  Spit(path, b);
  ExpectParseErrorAt(ReadFeatures(path).status(), path, bytes.size(), b.size(),
                     "got 4 more bytes");

  // Non-finite keypoint values.
  b = bytes;
  const float nan = std::nanf("");
  std::memcpy(&b[31 + 20 + 8], &nan, 4);  // scale of keypoint 1
  Spit(path, b);
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 31 + 28, b.size(),
                     "finite scale of keypoint 1");

  // Another kind of file.
  ASSERT_TRUE(WriteMatches({}, path).ok());
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 0, 18,
                     "got \"PMTCH\\x00\"");
  Spit(path, "PF");
  ExpectParseErrorAt(ReadFeatures(path).status(), path, 0, 2,
                     "and the end of the file");
}

TEST(FeaturesFile, MissingFileIsNotFound) {
  auto f = ReadFeatures("/nonexistent/x.pfeat");
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kNotFound);
  EXPECT_NE(f.status().message().find("/nonexistent/x.pfeat"),
            std::string::npos);
}

std::vector<PairMatches> SomeMatches() {
  std::vector<PairMatches> pairs;
  pairs.push_back({0, 1, {{0, 5}, {1, 2}, {7, 7}}});
  pairs.push_back({0, 2, {}});
  pairs.push_back({3, 9, {{4294967295u, 0}, {12, 4000000000u}}});
  return pairs;
}

TEST(MatchesFile, RoundTripsExactly) {
  TempDir dir;
  const std::string path = dir.Sub("m.bin");
  for (const auto& pairs : {std::vector<PairMatches>{}, SomeMatches()}) {
    ASSERT_TRUE(WriteMatches(pairs, path).ok());
    auto back = ReadMatches(path);
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    ASSERT_EQ(back->size(), pairs.size());
    for (size_t k = 0; k < pairs.size(); ++k) {
      EXPECT_EQ((*back)[k].image1, pairs[k].image1);
      EXPECT_EQ((*back)[k].image2, pairs[k].image2);
      ASSERT_EQ((*back)[k].matches.size(), pairs[k].matches.size());
      for (size_t i = 0; i < pairs[k].matches.size(); ++i) {
        EXPECT_EQ((*back)[k].matches[i].idx1, pairs[k].matches[i].idx1);
        EXPECT_EQ((*back)[k].matches[i].idx2, pairs[k].matches[i].idx2);
      }
    }
  }
  const std::string s = Slurp(path);
  EXPECT_EQ(s.size(), 18u + 3 * 16 + 5 * 8);
  EXPECT_EQ(s.substr(0, 10), std::string("PMTCH\0\x01\0\0\0", 10));
  EXPECT_EQ(s.substr(10, 8), std::string("\x03\0\0\0\0\0\0\0", 8));
}

TEST(MatchesFile, EveryTruncationIsAParseError) {
  TempDir dir;
  const std::string good = dir.Sub("good.bin");
  ASSERT_TRUE(WriteMatches(SomeMatches(), good).ok());
  const std::string bytes = Slurp(good);
  const std::string path = dir.Sub("cut.bin");
  for (size_t n = 0; n < bytes.size(); ++n) {
    SCOPED_TRACE(n);
    Spit(path, bytes.substr(0, n));
    auto m = ReadMatches(path);
    ASSERT_FALSE(m.ok());
    EXPECT_EQ(m.status().code(), StatusCode::kParseError);
    EXPECT_NE(m.status().message().find(path + ": byte "), std::string::npos)
        << m.status().message();
    EXPECT_NE(
        m.status().message().find("(file has " + std::to_string(n) + " bytes)"),
        std::string::npos)
        << m.status().message();
  }
  Spit(path, bytes.substr(0, 12));
  ExpectParseErrorAt(ReadMatches(path).status(), path, 10, 12, "pair count");
  // Three pairs need at least 48 bytes after the header.
  Spit(path, bytes.substr(0, 62));
  ExpectParseErrorAt(ReadMatches(path).status(), path, 10, 62,
                     "count of image pairs");
  // Pairs 0 and 1 are complete (18 + 40 + 16 = 74), the header of pair 2 is
  // cut.
  Spit(path, bytes.substr(0, 78));
  ExpectParseErrorAt(ReadMatches(path).status(), path, 74, 78,
                     "header of pair 2");
  // Pair 2 promises 2 matches, one is there.
  Spit(path, bytes.substr(0, bytes.size() - 8));
  ExpectParseErrorAt(ReadMatches(path).status(), path, 74 + 8, bytes.size() - 8,
                     "count of matches of pair 2");
}

TEST(MatchesFile, CorruptFilesAreParseErrors) {
  TempDir dir;
  const std::string good = dir.Sub("good.bin");
  ASSERT_TRUE(WriteMatches(SomeMatches(), good).ok());
  const std::string bytes = Slurp(good);
  const std::string path = dir.Sub("bad.bin");

  std::string b = bytes;
  b[0] = 'Q';
  Spit(path, b);
  ExpectParseErrorAt(ReadMatches(path).status(), path, 0, b.size(),
                     "expected the magic \"PMTCH\\x00\"");

  b = bytes;
  PutLE(&b, 6, 0, 4);
  Spit(path, b);
  ExpectParseErrorAt(ReadMatches(path).status(), path, 6, b.size(),
                     "expected format version 1, got 0");

  for (uint64_t count :
       {uint64_t{1} << 33, std::numeric_limits<uint64_t>::max()}) {
    b = bytes;
    PutLE(&b, 10, count, 8);
    Spit(path, b);
    ExpectParseErrorAt(ReadMatches(path).status(), path, 10, b.size(),
                       "count of image pairs");
    b = bytes;
    PutLE(&b, 18 + 8, count, 8);  // matches of pair 0
    Spit(path, b);
    ExpectParseErrorAt(ReadMatches(path).status(), path, 26, b.size(),
                       "count of matches of pair 0");
  }

  b = bytes;
  PutLE(&b, 10, 2, 8);  // pair 2 left over
  Spit(path, b);
  ExpectParseErrorAt(ReadMatches(path).status(), path, 74, b.size(),
                     "after 2 image pairs");
  b = bytes + std::string(3, '\0');
  Spit(path, b);
  ExpectParseErrorAt(ReadMatches(path).status(), path, bytes.size(), b.size(),
                     "got 3 more bytes");

  ASSERT_TRUE(
      WriteFeatures(RandomFeatures(FeatureType::kOrb, 1, 1), path).ok());
  ExpectParseErrorAt(ReadMatches(path).status(), path, 0, 31 + 52,
                     "got \"PFEAT\\x00\"");
}

}  // namespace
}  // namespace percept::features
