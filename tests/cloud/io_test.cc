// Unit tests of the point-cloud and mesh I/O on synthetic files.
#include "percept/cloud/io.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "../../modules/cloud/src/lzf.h"
#include "test_util.h"

namespace percept::cloud {
namespace {

using test::Slurp;
using test::Spit;
using test::TempDir;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

template <typename T>
void Append(std::string* out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out->append(b, sizeof(T));
}

template <typename T>
void AppendBigEndian(std::string* out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  for (size_t k = 0; k < sizeof(T); ++k) out->push_back(b[sizeof(T) - 1 - k]);
}

// A small cloud with every attribute.
PointSet FullCloud(size_t n = 5) {
  PointSet ps;
  ps.positions.resize(3, static_cast<Eigen::Index>(n));
  ps.normals.resize(3, static_cast<Eigen::Index>(n));
  ps.colors.resize(3, static_cast<Eigen::Index>(n));
  ps.intensities.resize(static_cast<Eigen::Index>(n));
  ps.labels.resize(static_cast<Eigen::Index>(n));
  for (Eigen::Index i = 0; i < static_cast<Eigen::Index>(n); ++i) {
    ps.positions.col(i) << 0.1 * i + 0.123456789, -0.5 * i + 1e-7, 2.25 + i * 0.3333333333;
    Eigen::Vector3f nrm(1.0f, static_cast<float>(i), 0.5f);
    ps.normals.col(i) = nrm.normalized();
    ps.colors.col(i) << static_cast<uint8_t>(10 * i), static_cast<uint8_t>(255 - i),
        static_cast<uint8_t>(i * 7 + 1);
    ps.intensities(i) = 0.25f * static_cast<float>(i) + 0.1f;
    ps.labels(i) = static_cast<int>(i * 3 + 1);
  }
  return ps;
}

void ExpectSameCloud(const PointSet& a, const PointSet& b, double tol) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_LE((a.World(i) - b.World(i)).norm(), tol) << "point " << i;
  }
  ASSERT_EQ(a.HasNormals(), b.HasNormals());
  if (a.HasNormals()) {
    EXPECT_TRUE(a.normals.isApprox(b.normals, 1e-6f));
  }
  ASSERT_EQ(a.HasColors(), b.HasColors());
  if (a.HasColors()) {
    EXPECT_TRUE(a.colors == b.colors);
  }
  ASSERT_EQ(a.HasIntensities(), b.HasIntensities());
  if (a.HasIntensities()) {
    EXPECT_TRUE(a.intensities.isApprox(b.intensities, 1e-6f));
  }
  ASSERT_EQ(a.HasLabels(), b.HasLabels());
  if (a.HasLabels()) {
    EXPECT_TRUE(a.labels == b.labels);
  }
}

// The error of reading `bytes` saved as `name`; fails the test when it loads.
std::string ReadError(const TempDir& dir, const std::string& name, const std::string& bytes,
                      const ReadCloudOptions& options = {}) {
  const std::string path = dir.Sub(name);
  Spit(path, bytes);
  auto r = ReadCloud(path, options);
  EXPECT_FALSE(r.ok()) << name << " loaded but should not";
  if (r.ok()) return "";
  EXPECT_NE(r.status().message().find(path), std::string::npos) << r.status().message();
  return r.status().message();
}

#define EXPECT_CONTAINS(haystack, needle)                                      \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos)             \
      << "expected to find [" << (needle) << "] in [" << (haystack) << "]"

// ---------------------------------------------------------------------------

TEST(CloudIoTest, UnitsNamesAndFactors) {
  EXPECT_EQ(*UnitsFromName("m"), Units::kMetres);
  EXPECT_EQ(*UnitsFromName("Meters"), Units::kMetres);
  EXPECT_EQ(*UnitsFromName("cm"), Units::kCentimetres);
  EXPECT_EQ(*UnitsFromName("millimetres"), Units::kMillimetres);
  auto bad = UnitsFromName("inch");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_CONTAINS(bad.status().message(), "inch");
  EXPECT_STREQ(UnitsName(Units::kCentimetres), "cm");
  EXPECT_DOUBLE_EQ(MetresPerUnit(Units::kMillimetres), 0.001);
  EXPECT_DOUBLE_EQ(MetresPerUnit(Units::kCentimetres), 0.01);
  EXPECT_DOUBLE_EQ(MetresPerUnit(Units::kMetres), 1.0);
}

TEST(CloudIoTest, FormatForPathByExtension) {
  EXPECT_EQ(*FormatForPath("a/b.ply", CloudFormat::kAuto), CloudFormat::kPly);
  EXPECT_EQ(*FormatForPath("b.PCD", CloudFormat::kAuto), CloudFormat::kPcd);
  for (const char* p : {"c.xyz", "c.txt", "c.pts", "c.CSV"}) {
    EXPECT_EQ(*FormatForPath(p, CloudFormat::kAuto), CloudFormat::kXyz) << p;
  }
  EXPECT_EQ(*FormatForPath("c.las", CloudFormat::kPly), CloudFormat::kPly);
  auto bad = FormatForPath("scan.las", CloudFormat::kAuto);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_CONTAINS(bad.status().message(), "scan.las");
  EXPECT_CONTAINS(bad.status().message(), ".ply");
  EXPECT_FALSE(FormatForPath("noext", CloudFormat::kAuto).ok());
}

TEST(CloudIoTest, MissingFileIsNotFound) {
  TempDir dir;
  const std::string path = dir.Sub("nope.ply");
  auto r = ReadCloud(path);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
  EXPECT_CONTAINS(r.status().message(), path);
}

TEST(CloudIoTest, UnknownExtensionOnReadAndWrite) {
  TempDir dir;
  Spit(dir.Sub("a.las"), "1 2 3\n");
  auto r = ReadCloud(dir.Sub("a.las"));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(WriteCloud(dir.Sub("b.las"), FullCloud()).ok());
  // An explicit format overrides the extension.
  ReadCloudOptions o;
  o.format = CloudFormat::kXyz;
  auto ok = ReadCloud(dir.Sub("a.las"), o);
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ(ok->size(), 1u);
}

TEST(CloudIoTest, EmptyFilesAreErrors) {
  TempDir dir;
  for (const char* name : {"e.ply", "e.pcd", "e.xyz"}) {
    const std::string msg = ReadError(dir, name, "");
    EXPECT_CONTAINS(msg, "empty");
  }
  // Only comments: no data lines.
  EXPECT_CONTAINS(ReadError(dir, "c.xyz", "# nothing\n\n"), "no data lines");
}

TEST(CloudIoTest, ReadingAFolderIsAnError) {
  TempDir dir;
  std::filesystem::create_directories(dir.Sub("d.ply"));
  auto r = ReadCloud(dir.Sub("d.ply"));
  ASSERT_FALSE(r.ok());
  EXPECT_CONTAINS(r.status().message(), "folder");
}

TEST(CloudIoTest, AllNaNIsAnErrorUnlessKept) {
  TempDir dir;
  const std::string bytes = "nan nan nan\nnan 1 2\n";
  EXPECT_CONTAINS(ReadError(dir, "n.xyz", bytes), "no finite points");
  ReadCloudOptions keep;
  keep.drop_non_finite = false;
  auto r = ReadCloud(dir.Sub("n.xyz"), keep);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->size(), 2u);
}

TEST(CloudIoTest, NonFinitePointsAreDroppedAndCounted) {
  TempDir dir;
  Spit(dir.Sub("p.xyz"), "1 2 3\nnan 0 0\n4 5 inf\n7 8 9\n");
  CloudFileInfo info;
  auto r = ReadCloud(dir.Sub("p.xyz"), {}, &info);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->size(), 2u);
  EXPECT_EQ(info.points_in_file, 4u);
  EXPECT_EQ(info.non_finite_dropped, 2u);
  EXPECT_EQ(r->World(1), Eigen::Vector3d(7, 8, 9));
}

TEST(CloudIoTest, OnePointAndDuplicatesLoad) {
  TempDir dir;
  for (const bool binary : {true, false}) {
    PointSet one;
    one.positions = Eigen::Matrix3Xd::Constant(3, 1, 0.5);
    for (const char* name : {"one.ply", "one.pcd", "one.xyz"}) {
      WriteCloudOptions w;
      w.binary = binary;
      ASSERT_TRUE(WriteCloud(dir.Sub(name), one, w).ok()) << name;
      auto r = ReadCloud(dir.Sub(name));
      ASSERT_TRUE(r.ok()) << name << ": " << r.status().ToString();
      EXPECT_EQ(r->size(), 1u);
      EXPECT_EQ(r->World(0), Eigen::Vector3d(0.5, 0.5, 0.5));
    }
  }
  Spit(dir.Sub("dup.xyz"), "1 1 1\n1 1 1\n1 1 1\n");
  auto r = ReadCloud(dir.Sub("dup.xyz"));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->size(), 3u);
}

TEST(CloudIoTest, RoundTripEveryFormatAndEncoding) {
  TempDir dir;
  const PointSet ps = FullCloud(7);
  for (const char* name : {"a.ply", "a.pcd", "a.xyz", "a.txt", "a.csv"}) {
    for (const bool binary : {true, false}) {
      WriteCloudOptions w;
      w.binary = binary;
      const std::string path = dir.Sub(name);
      ASSERT_TRUE(WriteCloud(path, ps, w).ok()) << name;
      CloudFileInfo info;
      auto r = ReadCloud(path, {}, &info);
      ASSERT_TRUE(r.ok()) << name << " " << binary << ": " << r.status().ToString();
      SCOPED_TRACE(std::string(name) + (binary ? " binary" : " ascii") + " " + info.format);
      // PCD stores small coordinates as float32 (PCL's point types read
      // nothing else): exact to float precision only.
      const bool pcd = std::string(name) == "a.pcd";
      ExpectSameCloud(ps, *r, pcd ? 1e-6 : 1e-12);
      if (pcd) {
        EXPECT_NE(Slurp(path).find("\nSIZE 4 4 4"), std::string::npos);
      }
      EXPECT_EQ(info.points_in_file, 7u);
    }
  }
}

TEST(CloudIoTest, WriteLeavesNoTemporaryFiles) {
  TempDir dir;
  ASSERT_TRUE(WriteCloud(dir.Sub("x.ply"), FullCloud()).ok());
  ASSERT_TRUE(WriteCloud(dir.Sub("x.ply"), FullCloud(3)).ok());  // overwrite
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1);
  auto r = ReadCloud(dir.Sub("x.ply"));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->size(), 3u);
}

TEST(CloudIoTest, WriteRejectsInconsistentPointSet) {
  TempDir dir;
  PointSet ps = FullCloud(4);
  ps.labels.resize(2);
  const Status s = WriteCloud(dir.Sub("bad.ply"), ps);
  ASSERT_FALSE(s.ok());
  EXPECT_CONTAINS(s.message(), "bad.ply");
  EXPECT_FALSE(std::filesystem::exists(dir.Sub("bad.ply")));
}

TEST(CloudIoTest, LargeCoordinatesGetALocalOriginAndSurviveRoundTrips) {
  TempDir dir;
  // Georeferenced-style coordinates with sub-millimetre detail.
  PointSet ps;
  ps.positions.resize(3, 50);
  for (Eigen::Index i = 0; i < 50; ++i) {
    ps.positions.col(i) << 1e7 + 0.1234567 * i, -2e7 + 0.0004321 * i, 5e6 + 1.0000001 * i;
  }
  for (const char* name : {"g.ply", "g.pcd", "g.xyz"}) {
    for (const bool binary : {true, false}) {
      WriteCloudOptions w;
      w.binary = binary;
      ASSERT_TRUE(WriteCloud(dir.Sub(name), ps, w).ok());
      auto r1 = ReadCloud(dir.Sub(name));
      ASSERT_TRUE(r1.ok()) << r1.status().ToString();
      SCOPED_TRACE(std::string(name) + (binary ? " binary" : " ascii"));
      // Origin: bounding-box centre rounded to 1 m; positions small.
      EXPECT_EQ(r1->origin, Eigen::Vector3d(std::round(1e7 + 0.1234567 * 24.5),
                                            std::round(-2e7 + 0.0004321 * 24.5),
                                            std::round(5e6 + 1.0000001 * 24.5)));
      EXPECT_LT(r1->positions.cwiseAbs().maxCoeff(), 100.0);
      // read -> write -> read keeps every point to far better than 1 mm.
      ASSERT_TRUE(WriteCloud(dir.Sub(std::string("2") + name), *r1, w).ok());
      auto r2 = ReadCloud(dir.Sub(std::string("2") + name));
      ASSERT_TRUE(r2.ok());
      ASSERT_EQ(r2->size(), ps.size());
      for (size_t i = 0; i < ps.size(); ++i) {
        EXPECT_LT((r2->World(i) - ps.World(i)).cwiseAbs().maxCoeff(), 1e-6) << i;
      }
    }
  }
  // Below the threshold nothing moves.
  ASSERT_TRUE(WriteCloud(dir.Sub("small.ply"), FullCloud()).ok());
  auto small = ReadCloud(dir.Sub("small.ply"));
  ASSERT_TRUE(small.ok());
  EXPECT_EQ(small->origin, Eigen::Vector3d::Zero());
  // A lower threshold moves a small cloud too.
  ReadCloudOptions o;
  o.local_origin_threshold = 1.0;
  auto shifted = ReadCloud(dir.Sub("small.ply"), o);
  ASSERT_TRUE(shifted.ok());
  ExpectSameCloud(*small, *shifted, 1e-12);
}

TEST(CloudIoTest, UnitsOnReadAndWrite) {
  TempDir dir;
  Spit(dir.Sub("mm.xyz"), "1000 2000 -3000\n1 2 3\n");
  ReadCloudOptions o;
  o.units = Units::kMillimetres;
  auto r = ReadCloud(dir.Sub("mm.xyz"), o);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->World(0).isApprox(Eigen::Vector3d(1, 2, -3)));
  EXPECT_TRUE(r->World(1).isApprox(Eigen::Vector3d(0.001, 0.002, 0.003)));
  // Written in centimetres, read back as centimetres.
  for (const char* name : {"cm.xyz", "cm.ply", "cm.pcd"}) {
    WriteCloudOptions w;
    w.units = Units::kCentimetres;
    ASSERT_TRUE(WriteCloud(dir.Sub(name), *r, w).ok());
    auto as_m = ReadCloud(dir.Sub(name));
    ASSERT_TRUE(as_m.ok());
    EXPECT_NEAR(as_m->World(0).x(), 100.0, 1e-9) << name;
    ReadCloudOptions cm;
    cm.units = Units::kCentimetres;
    auto back = ReadCloud(dir.Sub(name), cm);
    ASSERT_TRUE(back.ok());
    EXPECT_NEAR((back->World(0) - Eigen::Vector3d(1, 2, -3)).norm(), 0, 1e-12) << name;
  }
  EXPECT_CONTAINS(Slurp(dir.Sub("cm.xyz")), "100 200 -300");
}

// ---------------------------------------------------------------------------
// PLY.

std::string PlyHeader(const std::string& format, const std::string& elements) {
  return "ply\nformat " + format + " 1.0\ncomment test\n" + elements + "end_header\n";
}

TEST(PlyIoTest, AsciiWithAttributesAndSkippedProperties) {
  TempDir dir;
  const std::string bytes = PlyHeader("ascii",
                                      "element vertex 2\n"
                                      "property float x\nproperty float y\nproperty float z\n"
                                      "property float confidence\n"
                                      "property float nx\nproperty float ny\nproperty float nz\n"
                                      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                                      "property float scalar_intensity\nproperty int label\n"
                                      "element face 1\nproperty list uchar int vertex_indices\n") +
                            "1 2 3 0.9 0 0 1 255 128 0 0.5 7\n"
                            "-1.5 +2e-3 4 0.1 1 0 0 1 2 3 1.5 -2\n"
                            "3 0 1 1\n";
  Spit(dir.Sub("a.ply"), bytes);
  CloudFileInfo info;
  auto r = ReadCloud(dir.Sub("a.ply"), {}, &info);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(info.format, "ply ascii");
  EXPECT_EQ(info.fields, (std::vector<std::string>{"x", "y", "z", "confidence", "nx", "ny", "nz",
                                                   "red", "green", "blue", "scalar_intensity",
                                                   "label"}));
  ASSERT_EQ(r->size(), 2u);
  EXPECT_EQ(r->World(1), Eigen::Vector3d(-1.5, 2e-3, 4));
  ASSERT_TRUE(r->HasNormals());
  EXPECT_EQ(r->normals.col(1), Eigen::Vector3f(1, 0, 0));
  ASSERT_TRUE(r->HasColors());
  EXPECT_EQ(r->colors(0, 0), 255);
  EXPECT_EQ(r->colors(1, 0), 128);
  EXPECT_EQ(r->colors(2, 1), 3);
  ASSERT_TRUE(r->HasIntensities());
  EXPECT_FLOAT_EQ(r->intensities(1), 1.5f);
  ASSERT_TRUE(r->HasLabels());
  EXPECT_EQ(r->labels(0), 7);
  EXPECT_EQ(r->labels(1), -2);
}

TEST(PlyIoTest, BinaryElementsBeforeAndAfterVertexAreSkipped) {
  TempDir dir;
  for (const bool big : {false, true}) {
    std::string bytes = PlyHeader(big ? "binary_big_endian" : "binary_little_endian",
                                  "element face 2\nproperty list uchar int vertex_indices\n"
                                  "property short flags\n"
                                  "element camera 1\nproperty double k1\n"
                                  "element vertex 3\nproperty float32 x\nproperty float64 y\n"
                                  "property int16 z\nproperty list ushort uint8 extra\n"
                                  "property uint8 scalar_label\n"
                                  "element range_grid 4\nproperty list uchar int vertex_indices\n");
    auto put = [&](auto v) {
      if (big) {
        AppendBigEndian(&bytes, v);
      } else {
        Append(&bytes, v);
      }
    };
    // faces
    put(uint8_t{3}); put(int32_t{0}); put(int32_t{1}); put(int32_t{2}); put(int16_t{-1});
    put(uint8_t{0}); put(int16_t{5});
    put(1.5);  // camera
    for (int i = 0; i < 3; ++i) {
      put(static_cast<float>(i) + 0.5f);
      put(-1.25 * i);
      put(static_cast<int16_t>(-100 * i));
      put(static_cast<uint16_t>(i));  // list of i bytes
      for (int k = 0; k < i; ++k) put(uint8_t{9});
      put(static_cast<uint8_t>(200 + i));
    }
    // range_grid: present but never needed; leave it truncated on purpose.
    put(uint8_t{1});
    Spit(dir.Sub("b.ply"), bytes);
    CloudFileInfo info;
    auto r = ReadCloud(dir.Sub("b.ply"), {}, &info);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(info.format, big ? "ply binary_big_endian" : "ply binary_little_endian");
    ASSERT_EQ(r->size(), 3u);
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(r->World(static_cast<size_t>(i)), Eigen::Vector3d(i + 0.5, -1.25 * i, -100 * i));
      EXPECT_EQ(r->labels(i), 200 + i);
    }
    EXPECT_FALSE(r->HasNormals());
  }
}

TEST(PlyIoTest, FloatColoursAreScaled) {
  TempDir dir;
  Spit(dir.Sub("c.ply"),
       PlyHeader("ascii",
                 "element vertex 1\nproperty double x\nproperty double y\nproperty double z\n"
                 "property float diffuse_red\nproperty float diffuse_green\n"
                 "property float diffuse_blue\n") +
           "0 0 0 1.0 0.5 0\n");
  auto r = ReadCloud(dir.Sub("c.ply"));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_TRUE(r->HasColors());
  EXPECT_EQ(r->colors(0, 0), 255);
  EXPECT_EQ(r->colors(1, 0), 128);
  EXPECT_EQ(r->colors(2, 0), 0);
}

TEST(PlyIoTest, CrlfHeaderAndCharTypes) {
  TempDir dir;
  std::string bytes =
      "ply\r\nformat binary_little_endian 1.0\r\nelement vertex 2\r\nproperty char x\r\n"
      "property uchar y\r\nproperty uint z\r\nend_header\r\n";
  Append(&bytes, int8_t{-3}); Append(&bytes, uint8_t{250}); Append(&bytes, uint32_t{70000});
  Append(&bytes, int8_t{4}); Append(&bytes, uint8_t{0}); Append(&bytes, uint32_t{1});
  Spit(dir.Sub("t.ply"), bytes);
  auto r = ReadCloud(dir.Sub("t.ply"));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->size(), 2u);
  EXPECT_EQ(r->World(0), Eigen::Vector3d(-3, 250, 70000));
  EXPECT_EQ(r->World(1), Eigen::Vector3d(4, 0, 1));
}

TEST(PlyIoTest, HeaderErrorsNameLineAndColumn) {
  TempDir dir;
  const std::string xyz = "property float x\nproperty float y\nproperty float z\n";
  // Missing end_header.
  EXPECT_CONTAINS(ReadError(dir, "h1.ply", "ply\nformat ascii 1.0\nelement vertex 1\n" + xyz),
                  "expected 'end_header'");
  // Not a PLY file at all.
  EXPECT_CONTAINS(ReadError(dir, "h2.ply", "PLY?\n"), ":1:1: expected the PLY magic line");
  // Unknown format, with the column of the word.
  EXPECT_CONTAINS(ReadError(dir, "h3.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n"),
                  ":2:8: unknown PLY format 'binary_middle_endian'");
  // Vertex without x.
  EXPECT_CONTAINS(ReadError(dir, "h4.ply",
                            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\n"
                            "property float z\nend_header\n1 2\n"),
                  ":3:1: expected a scalar property x in element vertex");
  // No vertex element.
  EXPECT_CONTAINS(ReadError(dir, "h5.ply",
                            PlyHeader("ascii", "element face 0\nproperty list uchar int v\n")),
                  "expected an 'element vertex'");
  // Unknown property type.
  EXPECT_CONTAINS(ReadError(dir, "h6.ply",
                            PlyHeader("ascii", "element vertex 1\nproperty real x\n")),
                  ":5:10: unknown property type 'real'");
  // Property before element.
  EXPECT_CONTAINS(ReadError(dir, "h7.ply", PlyHeader("ascii", xyz)),
                  "expected an 'element' line before 'property'");
  // Unknown keyword.
  EXPECT_CONTAINS(ReadError(dir, "h8.ply", "ply\nformat ascii 1.0\nvertices 3\nend_header\n"),
                  ":3:1: expected a PLY header line");
  // Bad count.
  EXPECT_CONTAINS(ReadError(dir, "h9.ply", PlyHeader("ascii", "element vertex -4\n" + xyz)),
                  ":4:16: expected a non-negative element count");
  // No format line.
  EXPECT_CONTAINS(ReadError(dir, "h10.ply", "ply\nelement vertex 1\n" + xyz + "end_header\n1 2 3\n"),
                  "expected a 'format' line");
}

TEST(PlyIoTest, TruncatedBinaryBodyNamesOffsetAndSize) {
  TempDir dir;
  const std::string header =
      PlyHeader("binary_little_endian",
                "element vertex 10\nproperty float x\nproperty float y\nproperty float z\n");
  std::string bytes = header + std::string(100, '\0');
  const std::string msg = ReadError(dir, "t.ply", bytes);
  EXPECT_CONTAINS(msg, "byte " + std::to_string(header.size()));
  EXPECT_CONTAINS(msg, "10 vertex records of 12 bytes (120 bytes), only 100 bytes remain");
  // A huge declared count fails before allocating.
  const std::string huge =
      PlyHeader("binary_little_endian",
                "element vertex 18446744073709551615\nproperty float x\nproperty float y\n"
                "property float z\n") + std::string(24, '\0');
  EXPECT_CONTAINS(ReadError(dir, "huge.ply", huge), "vertex records");
  const std::string huge_ascii =
      PlyHeader("ascii", "element vertex 4000000000\nproperty float x\nproperty float y\n"
                         "property float z\n") + "1 2 3\n";
  EXPECT_CONTAINS(ReadError(dir, "huge_a.ply", huge_ascii), "declares 4000000000 records");
}

TEST(PlyIoTest, CorruptListsBeforeVertexAreBounded) {
  TempDir dir;
  std::string bytes = PlyHeader("binary_little_endian",
                                "element face 1\nproperty list uint int vertex_indices\n"
                                "element vertex 1\nproperty float x\nproperty float y\n"
                                "property float z\n");
  const size_t at = bytes.size();
  Append(&bytes, uint32_t{0xffffffffu});  // a list that cannot fit
  Append(&bytes, 1.0f); Append(&bytes, 2.0f); Append(&bytes, 3.0f);
  const std::string msg = ReadError(dir, "l.ply", bytes);
  EXPECT_CONTAINS(msg, "byte " + std::to_string(at + 4));
  EXPECT_CONTAINS(msg, "4294967295 list values");
  // Negative list count.
  std::string neg = PlyHeader("binary_little_endian",
                              "element face 1\nproperty list char int vertex_indices\n"
                              "element vertex 1\nproperty float x\nproperty float y\n"
                              "property float z\n");
  Append(&neg, int8_t{-2});
  EXPECT_CONTAINS(ReadError(dir, "n.ply", neg), "non-negative list count");
}

TEST(PlyIoTest, AsciiBodyErrorsNameLineAndColumn) {
  TempDir dir;
  const std::string header = PlyHeader(
      "ascii", "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n");
  // The header has 8 lines: the body starts on line 9.
  EXPECT_CONTAINS(ReadError(dir, "b1.ply", header + "1 2 3\n4 five 6\n7 8 9\n"),
                  ":10:3: expected a number for property y of vertex 1, found 'five'");
  EXPECT_CONTAINS(ReadError(dir, "b2.ply", header + "1 2 3\n4 5 6\n7 8          \n"),
                  "expected property z of vertex 2 (of 3), the file ends first");
}

TEST(PlyIoTest, VertexCountZeroIsAnError) {
  TempDir dir;
  EXPECT_CONTAINS(ReadError(dir, "z.ply",
                            PlyHeader("ascii", "element vertex 0\nproperty float x\n"
                                               "property float y\nproperty float z\n")),
                  "no points");
}

// ---------------------------------------------------------------------------
// PCD.

std::string PcdHeader(const std::string& fields, const std::string& size, const std::string& type,
                      const std::string& count, int width, int height, const std::string& data) {
  return "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS " + fields + "\nSIZE " +
         size + "\nTYPE " + type + "\nCOUNT " + count + "\nWIDTH " + std::to_string(width) +
         "\nHEIGHT " + std::to_string(height) + "\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " +
         std::to_string(width * height) + "\nDATA " + data + "\n";
}

// LZF data made of literal runs only (valid LZF, no compression).
std::string LzfLiterals(const std::string& raw) {
  std::string out;
  for (size_t i = 0; i < raw.size(); i += 32) {
    const size_t len = std::min<size_t>(32, raw.size() - i);
    out.push_back(static_cast<char>(len - 1));
    out.append(raw, i, len);
  }
  return out;
}

TEST(PcdIoTest, BinaryWithPackedColourLabelAndSkippedFields) {
  TempDir dir;
  std::string bytes = PcdHeader("x y z rgb _ fpfh label", "4 4 4 4 1 4 1", "F F F F U F U",
                                "1 1 1 1 3 2 1", 3, 1, "binary");
  for (int i = 0; i < 3; ++i) {
    Append(&bytes, 1.0f * i); Append(&bytes, 2.0f * i); Append(&bytes, -0.5f * i);
    const uint32_t rgb = (10u * i << 16) | (20u * i << 8) | (30u * i);
    float packed;
    std::memcpy(&packed, &rgb, 4);
    Append(&bytes, packed);
    bytes.append(3, 'p');
    Append(&bytes, 9.0f); Append(&bytes, 9.0f);
    Append(&bytes, static_cast<uint8_t>(i + 1));
  }
  Spit(dir.Sub("b.pcd"), bytes);
  CloudFileInfo info;
  auto r = ReadCloud(dir.Sub("b.pcd"), {}, &info);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(info.format, "pcd binary");
  EXPECT_EQ(info.fields, (std::vector<std::string>{"x", "y", "z", "rgb", "_", "fpfh", "label"}));
  EXPECT_EQ(info.width, 3);
  EXPECT_EQ(info.height, 1);
  EXPECT_FALSE(info.has_viewpoint);
  ASSERT_EQ(r->size(), 3u);
  EXPECT_EQ(r->World(2), Eigen::Vector3d(2, 4, -1));
  ASSERT_TRUE(r->HasColors());
  EXPECT_EQ(r->colors.col(2), (Eigen::Matrix<uint8_t, 3, 1>(20, 40, 60)));
  ASSERT_TRUE(r->HasLabels());
  EXPECT_EQ(r->labels(2), 3);
  EXPECT_FALSE(r->HasNormals());
}

TEST(PcdIoTest, BinaryCompressedIsFieldMajor) {
  TempDir dir;
  // 2x2 organized, one NaN pixel; fields label x y z rgba as in mOSD.
  const int n = 4;
  std::string raw;
  const uint32_t labels[n] = {1, 0, 20, 31};
  const float xs[n] = {0.1f, NAN, 0.3f, 0.4f};
  for (uint32_t l : labels) Append(&raw, l);
  for (float x : xs) Append(&raw, x);
  for (int i = 0; i < n; ++i) Append(&raw, 0.5f * i);
  for (int i = 0; i < n; ++i) Append(&raw, 1.0f + i);
  for (int i = 0; i < n; ++i) Append(&raw, 0xff000000u | (0x10u * i << 16) | 0x0203u);
  const std::string lzf = LzfLiterals(raw);
  std::string bytes = PcdHeader("label x y z rgba", "4 4 4 4 4", "U F F F U", "1 1 1 1 1", 2, 2,
                                "binary_compressed");
  Append(&bytes, static_cast<uint32_t>(lzf.size()));
  Append(&bytes, static_cast<uint32_t>(raw.size()));
  bytes += lzf;
  Spit(dir.Sub("c.pcd"), bytes);
  CloudFileInfo info;
  auto r = ReadCloud(dir.Sub("c.pcd"), {}, &info);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(info.format, "pcd binary_compressed");
  EXPECT_EQ(info.width, 2);
  EXPECT_EQ(info.height, 2);
  EXPECT_EQ(info.points_in_file, 4u);
  EXPECT_EQ(info.non_finite_dropped, 1u);
  ASSERT_EQ(r->size(), 3u);
  EXPECT_EQ(r->labels, Eigen::Vector3i(1, 20, 31));
  EXPECT_EQ(r->World(2), Eigen::Vector3d(0.4f, 1.5, 4.0));
  EXPECT_EQ(r->colors.col(2), (Eigen::Matrix<uint8_t, 3, 1>(0x30, 2, 3)));

  // Errors of the compressed block.
  std::string too_long = PcdHeader("x y z", "4 4 4", "F F F", "1 1 1", 1, 1, "binary_compressed");
  Append(&too_long, uint32_t{1000});
  Append(&too_long, uint32_t{12});
  too_long += "xx";
  EXPECT_CONTAINS(ReadError(dir, "c1.pcd", too_long), "1000 bytes of LZF data, only 2 bytes");
  std::string wrong = PcdHeader("x y z", "4 4 4", "F F F", "1 1 1", 1, 1, "binary_compressed");
  Append(&wrong, uint32_t{13});
  Append(&wrong, uint32_t{16});
  wrong += LzfLiterals(std::string(12, '\0'));
  EXPECT_CONTAINS(ReadError(dir, "c2.pcd", wrong), "expected an uncompressed size of");
  std::string corrupt = PcdHeader("x y z", "4 4 4", "F F F", "1 1 1", 1, 1, "binary_compressed");
  const std::string bad_lzf = std::string("\x00" "a" "\xe0\x40\x05", 5);  // 6 bytes back after 1
  Append(&corrupt, static_cast<uint32_t>(bad_lzf.size()));
  Append(&corrupt, uint32_t{12});
  corrupt += bad_lzf;
  EXPECT_CONTAINS(ReadError(dir, "c3.pcd", corrupt), "corrupt LZF data");
  std::string short_block = PcdHeader("x y z", "4 4 4", "F F F", "1 1 1", 1, 1, "binary_compressed");
  Append(&short_block, uint32_t{2});
  EXPECT_CONTAINS(ReadError(dir, "c4.pcd", short_block), "expected 8 bytes");
  std::string impossible = PcdHeader("x y z", "4 4 4", "F F F", "1 1 1", 100000000, 1,
                                     "binary_compressed");
  Append(&impossible, uint32_t{3});
  Append(&impossible, uint32_t{1200000000});
  impossible += "abc";
  EXPECT_CONTAINS(ReadError(dir, "c5.pcd", impossible), "cannot come from 3 bytes");
}

TEST(PcdIoTest, AsciiWithNormalsIntensityAndPackedColours) {
  TempDir dir;
  // rgb as PCL writes it (an unsigned integer) and as older writers did (the
  // float whose bits are the colour).
  const uint32_t rgb = 0x00102030u;
  float packed;
  std::memcpy(&packed, &rgb, 4);
  char packed_text[64];
  std::snprintf(packed_text, sizeof(packed_text), "%.9g", packed);
  const std::string bytes =
      PcdHeader("x y z normal_x normal_y normal_z curvature rgb intensity", "4 4 4 4 4 4 4 4 4",
                "F F F F F F F F F", "1 1 1 1 1 1 1 1 1", 2, 1, "ascii") +
      "1 2 3 0 0 1 0.1 1056816 0.75\n"
      "4 5 nan 1 0 0 0.2 " + std::string(packed_text) + " 2\n";
  Spit(dir.Sub("a.pcd"), bytes);
  ReadCloudOptions keep;
  keep.drop_non_finite = false;
  auto r = ReadCloud(dir.Sub("a.pcd"), keep);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->size(), 2u);
  EXPECT_TRUE(std::isnan(r->positions(2, 1)));
  EXPECT_EQ(r->normals.col(0), Eigen::Vector3f(0, 0, 1));
  EXPECT_EQ(r->colors.col(0), (Eigen::Matrix<uint8_t, 3, 1>(0x10, 0x20, 0x30)));
  EXPECT_EQ(r->colors.col(1), (Eigen::Matrix<uint8_t, 3, 1>(0x10, 0x20, 0x30)));
  EXPECT_FLOAT_EQ(r->intensities(0), 0.75f);
}

TEST(PcdIoTest, HeaderErrorsNameLineAndColumn) {
  TempDir dir;
  auto h = [](const std::string& body) { return "VERSION 0.7\n" + body; };
  EXPECT_CONTAINS(ReadError(dir, "e1.pcd", h("SIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n")),
                  ":5:1: expected a FIELDS line before DATA");
  EXPECT_CONTAINS(ReadError(dir, "e2.pcd",
                            h("FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n")),
                  ":3:1: expected 3 SIZE values (one per field), found 2");
  EXPECT_CONTAINS(ReadError(dir, "e3.pcd",
                            h("FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nDATA ascii\n1 2 3\n")),
                  ":4:10: expected a TYPE of F, U or I for field z, found 'Q'");
  EXPECT_CONTAINS(ReadError(dir, "e4.pcd",
                            h("FIELDS x y z\nSIZE 4 4 2\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n")),
                  ":3:10: expected a SIZE of 4 or 8 for field z");
  EXPECT_CONTAINS(ReadError(dir, "e5.pcd", h("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\n")),
                  "expected a DATA line");
  EXPECT_CONTAINS(ReadError(dir, "e6.pcd",
                            h("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 2\nPOINTS 3\n"
                              "DATA ascii\n")),
                  ":7:1: expected POINTS = WIDTH x HEIGHT = 2 x 2 = 4, found 3");
  EXPECT_CONTAINS(ReadError(dir, "e7.pcd",
                            h("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA zipped\n")),
                  ":6:6: unknown PCD DATA 'zipped'");
  EXPECT_CONTAINS(ReadError(dir, "e8.pcd",
                            h("FIELDS x y intensity\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n"
                              "1 2 3\n")),
                  ":2:1: expected a field z (COUNT 1) in FIELDS");
  EXPECT_CONTAINS(ReadError(dir, "e9.pcd", h("FIELDS x y z\nSIZES 4 4 4\n")),
                  ":3:1: expected a PCD header line");
  EXPECT_CONTAINS(ReadError(dir, "e10.pcd",
                            h("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH many\n")),
                  ":5:7: expected a non-negative integer, found 'many'");
  EXPECT_CONTAINS(ReadError(dir, "e11.pcd",
                            h("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\n"
                              "VIEWPOINT 0 0 0 1 0 0\nDATA ascii\n1 2 3\n")),
                  "expected 7 value(s) after VIEWPOINT");
}

TEST(PcdIoTest, BodyErrorsNamePosition) {
  TempDir dir;
  const std::string header = PcdHeader("x y z", "4 4 4", "F F F", "1 1 1", 5, 1, "binary");
  const std::string msg = ReadError(dir, "t.pcd", header + std::string(50, '\0'));
  EXPECT_CONTAINS(msg, "byte " + std::to_string(header.size()));
  EXPECT_CONTAINS(msg, "expected 5 points of 12 bytes, only 50 bytes follow the header");
  const std::string ascii = PcdHeader("x y z", "4 4 4", "F F F", "1 1 1", 2, 1, "ascii");
  // The header is 11 lines long.
  EXPECT_CONTAINS(ReadError(dir, "a.pcd", ascii + "1 2 3\n4 x 6\n"),
                  ":13:3: expected a number for field y of point 1, found 'x'");
  EXPECT_CONTAINS(ReadError(dir, "a2.pcd", ascii + "1 2 3\n"),
                  "expected 2 points of 3 values, but only 6 bytes follow the header");
  EXPECT_CONTAINS(ReadError(dir, "a3.pcd", ascii + "1 2 3\n4 5                \n"),
                  "expected field z of point 1 (of 2), the file ends first");
  EXPECT_CONTAINS(ReadError(dir, "z.pcd", PcdHeader("x y z", "4 4 4", "F F F", "1 1 1", 0, 1,
                                                    "binary")),
                  "no points");
}

TEST(PcdIoTest, ViewpointIsReported) {
  TempDir dir;
  std::string bytes =
      "VERSION .7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nWIDTH 1\nVIEWPOINT 1 0 0 1 0 0 0\n"
      "POINTS 1\nDATA binary\n";
  Append(&bytes, 1.0); Append(&bytes, 2.0); Append(&bytes, 3.0);
  Spit(dir.Sub("v.pcd"), bytes);
  CloudFileInfo info;
  auto r = ReadCloud(dir.Sub("v.pcd"), {}, &info);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(info.has_viewpoint);
  EXPECT_EQ(r->World(0), Eigen::Vector3d(1, 2, 3));
}

TEST(PcdIoTest, WritesSignedLabelsAsI) {
  TempDir dir;
  PointSet ps = FullCloud(3);
  ps.labels(1) = -5;
  ASSERT_TRUE(WriteCloud(dir.Sub("s.pcd"), ps).ok());
  EXPECT_CONTAINS(Slurp(dir.Sub("s.pcd")), "TYPE F F F F F F U F I\n");
  auto r = ReadCloud(dir.Sub("s.pcd"));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->labels(1), -5);
}

TEST(PcdLzfTest, DecompressesLiteralsAndOverlappingReferences) {
  // "abc" literal, then a reference 3 back of length 7: "abcabcabca".
  const uint8_t in[] = {2, 'a', 'b', 'c', (7 - 2) << 5, 2};
  uint8_t out[10];
  size_t written = 0;
  std::string err;
  ASSERT_TRUE(LzfDecompress(in, sizeof(in), out, sizeof(out), &written, &err)) << err;
  EXPECT_EQ(std::string(reinterpret_cast<char*>(out), written), "abcabcabca");
  // A long reference (length byte) of a single repeated byte.
  const uint8_t run[] = {0, 'z', 7 << 5, 100, 0};
  std::vector<uint8_t> big(1 + 7 + 100 + 2);
  ASSERT_TRUE(LzfDecompress(run, sizeof(run), big.data(), big.size(), &written, &err)) << err;
  EXPECT_EQ(written, big.size());
  for (uint8_t c : big) EXPECT_EQ(c, 'z');
  EXPECT_LE(big.size(), LzfMaxDecompressedSize(sizeof(run)));
}

TEST(PcdLzfTest, RejectsCorruptData) {
  uint8_t out[16];
  size_t written = 0;
  std::string err;
  const uint8_t before_start[] = {0, 'a', 1 << 5, 5};
  EXPECT_FALSE(LzfDecompress(before_start, sizeof(before_start), out, sizeof(out), &written, &err));
  EXPECT_CONTAINS(err, "before the start");
  const uint8_t short_literal[] = {5, 'a', 'b'};
  EXPECT_FALSE(LzfDecompress(short_literal, sizeof(short_literal), out, sizeof(out), &written, &err));
  EXPECT_CONTAINS(err, "past the end");
  const uint8_t overflow[] = {0, 'a', 7 << 5, 200, 0};
  EXPECT_FALSE(LzfDecompress(overflow, sizeof(overflow), out, sizeof(out), &written, &err));
  EXPECT_CONTAINS(err, "overflows");
  const uint8_t missing[] = {0, 'a', 1 << 5};
  EXPECT_FALSE(LzfDecompress(missing, sizeof(missing), out, sizeof(out), &written, &err));
}

// ---------------------------------------------------------------------------
// XYZ.

StatusOr<PointSet> ReadText(const TempDir& dir, const std::string& name, const std::string& text,
                            CloudFileInfo* info = nullptr) {
  Spit(dir.Sub(name), text);
  return ReadCloud(dir.Sub(name), {}, info);
}

TEST(XyzIoTest, ThreeColumnsWithCommentsBlankLinesAndCrlf) {
  TempDir dir;
  CloudFileInfo info;
  auto r = ReadText(dir, "a.xyz", "# a comment\r\n\r\n1 2 3\r\n  4\t5   6  \r\n// another\n7,8,9\n",
                    &info);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->size(), 3u);
  EXPECT_EQ(r->World(1), Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(r->World(2), Eigen::Vector3d(7, 8, 9));
  EXPECT_EQ(info.format, "xyz");
  EXPECT_EQ(info.fields, (std::vector<std::string>{"x", "y", "z"}));
  EXPECT_FALSE(r->HasLabels());
}

TEST(XyzIoTest, FourthColumnIsLabelWhenIntegralElseIntensity) {
  TempDir dir;
  CloudFileInfo info;
  auto labels = ReadText(dir, "l.txt", "512743.63\t5403547.33\t308.68\t0\r\n1\t2\t3\t1\r\n", &info);
  ASSERT_TRUE(labels.ok()) << labels.status().ToString();
  ASSERT_TRUE(labels->HasLabels());
  EXPECT_FALSE(labels->HasIntensities());
  EXPECT_EQ(labels->labels(0), 0);
  EXPECT_EQ(labels->labels(1), 1);
  EXPECT_EQ(info.fields.back(), "label");
  EXPECT_NEAR(labels->World(0).x(), 512743.63, 1e-9);
  auto intensity = ReadText(dir, "i.txt", "1 2 3 0.5\n1 2 3 7\n");
  ASSERT_TRUE(intensity.ok());
  ASSERT_TRUE(intensity->HasIntensities());
  EXPECT_FALSE(intensity->HasLabels());
  EXPECT_FLOAT_EQ(intensity->intensities(0), 0.5f);
}

TEST(XyzIoTest, SixColumnsAreColoursWhenBytesElseNormals) {
  TempDir dir;
  auto rgb = ReadText(dir, "c.xyz", "0 0 0 255 0 10\n1 1 1 3 4 5\n");
  ASSERT_TRUE(rgb.ok());
  ASSERT_TRUE(rgb->HasColors());
  EXPECT_FALSE(rgb->HasNormals());
  EXPECT_EQ(rgb->colors.col(0), (Eigen::Matrix<uint8_t, 3, 1>(255, 0, 10)));
  auto normals = ReadText(dir, "n.xyz", "0 0 0 0 0 1\n1 1 1 0.6 0.8 0\n");
  ASSERT_TRUE(normals.ok());
  ASSERT_TRUE(normals->HasNormals());
  EXPECT_FALSE(normals->HasColors());
  EXPECT_EQ(normals->normals.col(1), Eigen::Vector3f(0.6f, 0.8f, 0));
}

TEST(XyzIoTest, PtsCountLineAndSevenColumns) {
  TempDir dir;
  auto r = ReadText(dir, "s.pts", "2\n1 2 3 -1200 10 20 30\n4 5 6 300 40 50 60\n");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->size(), 2u);
  ASSERT_TRUE(r->HasIntensities());
  ASSERT_TRUE(r->HasColors());
  EXPECT_FLOAT_EQ(r->intensities(0), -1200.0f);
  EXPECT_EQ(r->colors.col(1), (Eigen::Matrix<uint8_t, 3, 1>(40, 50, 60)));
}

TEST(XyzIoTest, HeaderLinesNameColumns) {
  TempDir dir;
  CloudFileInfo info;
  auto r = ReadText(dir, "h.csv", "Z,Y,X,Classification,time\n3,2,1,6,0.5\n", &info);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->World(0), Eigen::Vector3d(1, 2, 3));
  ASSERT_TRUE(r->HasLabels());
  EXPECT_EQ(r->labels(0), 6);
  EXPECT_EQ(info.fields, (std::vector<std::string>{"Z", "Y", "X", "Classification", "time"}));
  // A commented header, as percept writes it.
  auto c = ReadText(dir, "c.xyz", "# x y z intensity\n1 2 3 4\n");
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(c->HasIntensities());
  EXPECT_FALSE(c->HasLabels());
  // A comment that merely starts with x y z and does not match the columns
  // is an ordinary comment.
  auto plain = ReadText(dir, "p.xyz", "# x y z coordinates in metres\n1 2 3 4\n");
  ASSERT_TRUE(plain.ok());
  EXPECT_TRUE(plain->HasLabels());
}

TEST(XyzIoTest, ErrorsNameLineAndColumn) {
  TempDir dir;
  EXPECT_CONTAINS(ReadError(dir, "e1.xyz", "1 2 3\n4 5 6\n7 8\n"),
                  ":3:4: expected 3 columns (as on line 1), found 2");
  EXPECT_CONTAINS(ReadError(dir, "e2.xyz", "1 2 3\n4 5 6 9\n"),
                  ":2:7: expected 3 columns (as on line 1), found 4");
  EXPECT_CONTAINS(ReadError(dir, "e3.xyz", "# c\n1 2 3\n4 5e 6\n"),
                  ":3:3: expected a number, found '5e'");
  EXPECT_CONTAINS(ReadError(dir, "e4.xyz", "1 2\n3 4\n"),
                  ":1:3: expected at least 3 columns (x y z), found 2");
  EXPECT_CONTAINS(ReadError(dir, "e5.xyz", "a b c\n1 2 3\n"),
                  "expected columns named x, y and z");
  EXPECT_CONTAINS(ReadError(dir, "e6.xyz", "x y z label\n1 2 3\n"),
                  ":2:1: expected 4 columns as named on line 1, found 3");
}

// ---------------------------------------------------------------------------
// Meshes.

struct Cube {
  std::vector<Eigen::Vector3d> v = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                    {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
  // Quads, counter-clockwise seen from outside (0-based).
  std::vector<std::array<int, 4>> quads = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                           {3, 7, 6, 2}, {0, 4, 7, 3}, {1, 2, 6, 5}};
  std::vector<std::array<int, 3>> Triangles() const {
    std::vector<std::array<int, 3>> t;
    for (const auto& q : quads) {
      t.push_back({q[0], q[1], q[2]});
      t.push_back({q[0], q[2], q[3]});
    }
    return t;
  }
  std::string Obj() const {
    std::string s = "# cube\n";
    for (const auto& p : v) s += "v " + std::to_string(p.x()) + " " + std::to_string(p.y()) + " " + std::to_string(p.z()) + "\n";
    for (const auto& q : quads) {
      s += "f";
      for (int i : q) s += " " + std::to_string(i + 1);
      s += "\n";
    }
    return s;
  }
  std::string Off() const {
    std::string s = "OFF\n8 12 0\n";
    for (const auto& p : v) s += std::to_string(p.x()) + " " + std::to_string(p.y()) + " " + std::to_string(p.z()) + "\n";
    for (const auto& t : Triangles()) {
      s += "3 " + std::to_string(t[0]) + " " + std::to_string(t[1]) + " " + std::to_string(t[2]) + "\n";
    }
    return s;
  }
  std::string Stl() const {
    std::string s = "solid cube\n";
    for (const auto& t : Triangles()) {
      const Eigen::Vector3d n = (v[t[1]] - v[t[0]]).cross(v[t[2]] - v[t[0]]).normalized();
      s += " facet normal " + std::to_string(n.x()) + " " + std::to_string(n.y()) + " " +
           std::to_string(n.z()) + "\n  outer loop\n";
      for (int i : t) {
        s += "   vertex " + std::to_string(v[i].x()) + " " + std::to_string(v[i].y()) + " " +
             std::to_string(v[i].z()) + "\n";
      }
      s += "  endloop\n endfacet\n";
    }
    return s + "endsolid cube\n";
  }
};

void ExpectOnCubeFaces(const PointSet& ps, double size) {
  ASSERT_TRUE(ps.HasNormals());
  for (size_t k = 0; k < ps.size(); ++k) {
    const auto i = static_cast<Eigen::Index>(k);
    const Eigen::Vector3d p = ps.World(k);
    const Eigen::Vector3f n = ps.normals.col(i);
    int axis = -1;
    for (int d = 0; d < 3; ++d) {
      if (std::abs(std::abs(n[d]) - 1.0f) < 1e-6f) axis = d;
    }
    ASSERT_GE(axis, 0) << "normal not axis-aligned: " << n.transpose();
    EXPECT_NEAR(n.norm(), 1.0f, 1e-6f);
    // The point lies on the face the (outward) normal belongs to.
    EXPECT_NEAR(p[axis], n[axis] > 0 ? size : 0.0, 1e-9) << p.transpose() << " n " << n.transpose();
    for (int d = 0; d < 3; ++d) {
      EXPECT_GE(p[d], -1e-9);
      EXPECT_LE(p[d], size + 1e-9);
    }
  }
}

TEST(MeshIoTest, UnitCubeInObjOffStl) {
  TempDir dir;
  const Cube cube;
  const std::pair<const char*, std::string> files[] = {
      {"cube.obj", cube.Obj()}, {"cube.off", cube.Off()}, {"cube.stl", cube.Stl()}};
  for (const auto& [name, text] : files) {
    SCOPED_TRACE(name);
    Spit(dir.Sub(name), text);
    auto mesh = ReadMesh(dir.Sub(name));
    ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
    EXPECT_EQ(mesh->triangles.cols(), 12);
    EXPECT_NEAR(mesh->Area(), 6.0, 1e-9);
    EXPECT_EQ(mesh->origin, Eigen::Vector3d::Zero());
    const PointSet ps = SampleMesh(*mesh, 3000, 7);
    ASSERT_EQ(ps.size(), 3000u);
    ExpectOnCubeFaces(ps, 1.0);
    // Every face gets about a sixth of the points.
    int per_face[6] = {0, 0, 0, 0, 0, 0};
    for (Eigen::Index i = 0; i < ps.normals.cols(); ++i) {
      for (int d = 0; d < 3; ++d) {
        if (std::abs(ps.normals(d, i)) > 0.5f) ++per_face[2 * d + (ps.normals(d, i) > 0)];
      }
    }
    for (int f = 0; f < 6; ++f) EXPECT_NEAR(per_face[f], 500, 100) << "face " << f;
  }
}

TEST(MeshIoTest, UnitsAndLargeCoordinates) {
  TempDir dir;
  Cube cube;
  for (auto& p : cube.v) p = p * 1000.0 + Eigen::Vector3d(3e7, 0, 0);  // mm, far away
  Spit(dir.Sub("far.obj"), cube.Obj());
  auto mesh = ReadMesh(dir.Sub("far.obj"), Units::kMillimetres);
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  EXPECT_NEAR(mesh->Area(), 6.0, 1e-6);
  EXPECT_EQ(mesh->origin, Eigen::Vector3d(30001, 1, 1));  // round(30000.5), ...
  const PointSet ps = SampleMesh(*mesh, 200, 1);
  EXPECT_EQ(ps.origin, mesh->origin);
  for (size_t i = 0; i < ps.size(); ++i) {
    const Eigen::Vector3d p = ps.World(i) - Eigen::Vector3d(30000, 0, 0);
    EXPECT_GE(p.minCoeff(), -1e-6);
    EXPECT_LE(p.maxCoeff(), 1.0 + 1e-6);
  }
}

TEST(MeshIoTest, SamplingIsAreaWeightedAndSeeded) {
  Mesh mesh;
  mesh.vertices.resize(3, 6);
  mesh.vertices << 0, 1, 0, 10, 13, 10,  //
      0, 0, 2, 0, 0, 2,                  //
      0, 0, 0, 0, 0, 0;
  mesh.triangles.resize(3, 3);
  mesh.triangles << 0, 3, 0, 1, 4, 0, 2, 5, 0;  // areas 1, 3 and a degenerate one
  EXPECT_NEAR(mesh.Area(), 4.0, 1e-12);
  const PointSet a = SampleMesh(mesh, 20000, 42);
  const PointSet b = SampleMesh(mesh, 20000, 42);
  const PointSet c = SampleMesh(mesh, 20000, 43);
  EXPECT_TRUE(a.positions == b.positions);
  EXPECT_FALSE(a.positions == c.positions);
  int first = 0;
  for (Eigen::Index i = 0; i < a.positions.cols(); ++i) first += a.positions(0, i) < 5 ? 1 : 0;
  EXPECT_NEAR(first / 20000.0, 0.25, 0.015);
  // Uniform within the triangle: the mean is the centroid.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  int m = 0;
  for (Eigen::Index i = 0; i < a.positions.cols(); ++i) {
    if (a.positions(0, i) > 5) {
      mean += a.positions.col(i);
      ++m;
    }
  }
  mean /= m;
  EXPECT_NEAR(mean.x(), (10 + 13 + 10) / 3.0, 0.05);
  EXPECT_NEAR(mean.y(), 2 / 3.0, 0.02);
  EXPECT_EQ(a.normals.col(0), Eigen::Vector3f(0, 0, 1));
  EXPECT_TRUE(SampleMesh(mesh, 0).empty());
}

TEST(MeshIoTest, ErrorsNameTheFile) {
  TempDir dir;
  auto missing = ReadMesh(dir.Sub("none.obj"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_CONTAINS(missing.status().message(), dir.Sub("none.obj"));
  Spit(dir.Sub("empty.stl"), "");
  auto empty = ReadMesh(dir.Sub("empty.stl"));
  ASSERT_FALSE(empty.ok());
  EXPECT_CONTAINS(empty.status().message(), "empty");
  Spit(dir.Sub("garbage.off"), "this is not a mesh\n\x01\x02\x03");
  auto garbage = ReadMesh(dir.Sub("garbage.off"));
  ASSERT_FALSE(garbage.ok());
  EXPECT_CONTAINS(garbage.status().message(), dir.Sub("garbage.off"));
  Spit(dir.Sub("points.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
  auto points = ReadMesh(dir.Sub("points.obj"));
  ASSERT_FALSE(points.ok());
  EXPECT_CONTAINS(points.status().message(), dir.Sub("points.obj"));
}

}  // namespace
}  // namespace percept::cloud
