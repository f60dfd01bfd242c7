// Tests for percept/core/ply.h: the header, ASCII and binary bodies parsed
// back by a small independent PLY reader.
#include "percept/core/ply.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

namespace percept {
namespace {

struct Property {
  std::string type;
  std::string name;
};

struct ParsedPly {
  std::string format;
  std::vector<std::string> comments;
  size_t vertex_count = 0;
  std::vector<Property> properties;
  size_t header_size = 0;  // bytes up to and including "end_header\n"
  std::vector<std::vector<double>> rows;  // one value per property
};

size_t TypeSize(const std::string& type) {
  if (type == "double") return 8;
  if (type == "float" || type == "int") return 4;
  if (type == "uchar") return 1;
  ADD_FAILURE() << "unexpected property type " << type;
  return 0;
}

// Little-endian decoding, byte by byte (independent of the host order).
uint64_t LittleEndian(const std::string& s, size_t off, size_t n) {
  uint64_t v = 0;
  for (size_t i = 0; i < n; ++i)
    v |= uint64_t(static_cast<uint8_t>(s[off + i])) << (8 * i);
  return v;
}

double Decode(const std::string& s, size_t off, const std::string& type) {
  if (type == "double") {
    const uint64_t bits = LittleEndian(s, off, 8);
    double d;
    std::memcpy(&d, &bits, 8);
    return d;
  }
  if (type == "float") {
    const uint32_t bits = static_cast<uint32_t>(LittleEndian(s, off, 4));
    float f;
    std::memcpy(&f, &bits, 4);
    return f;
  }
  if (type == "int") {
    return static_cast<int32_t>(static_cast<uint32_t>(LittleEndian(s, off, 4)));
  }
  return static_cast<uint8_t>(s[off]);
}

// Parses the header; then the body as ASCII or binary_little_endian. Fails
// the test on a malformed file.
ParsedPly Parse(const std::string& ply) {
  ParsedPly out;
  size_t pos = 0;
  auto next_line = [&](std::string* line) {
    const size_t nl = ply.find('\n', pos);
    if (nl == std::string::npos) return false;
    *line = ply.substr(pos, nl - pos);
    pos = nl + 1;
    return true;
  };
  std::string line;
  EXPECT_TRUE(next_line(&line));
  EXPECT_EQ(line, "ply");
  bool ended = false;
  while (next_line(&line)) {
    std::istringstream ss(line);
    std::string key;
    ss >> key;
    if (key == "format") {
      std::string version;
      ss >> out.format >> version;
      EXPECT_EQ(version, "1.0");
    } else if (key == "comment") {
      out.comments.push_back(line.size() > 8 ? line.substr(8) : "");
    } else if (key == "element") {
      std::string name;
      ss >> name >> out.vertex_count;
      EXPECT_EQ(name, "vertex");
    } else if (key == "property") {
      Property p;
      ss >> p.type >> p.name;
      out.properties.push_back(p);
    } else if (key == "end_header") {
      ended = true;
      break;
    } else {
      ADD_FAILURE() << "unexpected header line: " << line;
    }
  }
  EXPECT_TRUE(ended) << "no end_header";
  out.header_size = pos;

  if (out.format == "ascii") {
    for (size_t i = 0; i < out.vertex_count; ++i) {
      if (!next_line(&line)) {
        ADD_FAILURE() << "missing vertex line " << i;
        break;
      }
      std::istringstream ss(line);
      std::vector<double> row;
      for (size_t k = 0; k < out.properties.size(); ++k) {
        std::string token;
        ss >> token;
        EXPECT_FALSE(token.empty()) << "line " << i << " property " << k;
        row.push_back(std::stod(token));
      }
      std::string extra;
      EXPECT_FALSE(ss >> extra) << "extra token on line " << i << ": " << extra;
      out.rows.push_back(row);
    }
    EXPECT_EQ(pos, ply.size()) << "trailing data after the vertices";
  } else if (out.format == "binary_little_endian") {
    size_t record = 0;
    for (const Property& p : out.properties) record += TypeSize(p.type);
    EXPECT_EQ(ply.size(), out.header_size + out.vertex_count * record);
    if (ply.size() != out.header_size + out.vertex_count * record) return out;
    size_t off = out.header_size;
    for (size_t i = 0; i < out.vertex_count; ++i) {
      std::vector<double> row;
      for (const Property& p : out.properties) {
        row.push_back(Decode(ply, off, p.type));
        off += TypeSize(p.type);
      }
      out.rows.push_back(row);
    }
  } else {
    ADD_FAILURE() << "unknown format " << out.format;
  }
  return out;
}

std::vector<std::string> Names(const ParsedPly& ply) {
  std::vector<std::string> names;
  for (const Property& p : ply.properties)
    names.push_back(p.type + " " + p.name);
  return names;
}

// Five points with all attributes, a large origin, and values that need all
// 17 digits to round-trip.
PointSet MakeFullSet() {
  PointSet p;
  const Eigen::Index n = 5;
  p.origin = Eigen::Vector3d(654321.0, 5432109.0, 300.0);
  p.positions.resize(3, n);
  p.normals.resize(3, n);
  p.colors.resize(3, n);
  p.intensities.resize(n);
  p.labels.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double d = static_cast<double>(i);
    p.positions.col(i) =
        Eigen::Vector3d(0.1 * d + 1.0 / 3.0, -d / 7.0, 1e-3 * d - 2.5);
    const Eigen::Vector3f nrm =
        Eigen::Vector3f(0.3f * static_cast<float>(i), 1.f, -0.7f).normalized();
    p.normals.col(i) = nrm;
    p.colors.col(i) = Eigen::Matrix<uint8_t, 3, 1>(
        static_cast<uint8_t>(50 * i), static_cast<uint8_t>(255 - 3 * i), 7);
    p.intensities(i) = 1.0f / (1.0f + static_cast<float>(i));
    p.labels(i) = static_cast<int>(i) * 1000 - 2;
  }
  return p;
}

const std::vector<std::string> kFullProperties = {
    "double x",   "double y",        "double z",  "float nx",
    "float ny",   "float nz",        "uchar red", "uchar green",
    "uchar blue", "float intensity", "int label"};

void ExpectRowsMatch(const ParsedPly& ply, const PointSet& p) {
  ASSERT_EQ(ply.rows.size(), p.size());
  for (size_t k = 0; k < p.size(); ++k) {
    SCOPED_TRACE("vertex " + std::to_string(k));
    const auto i = static_cast<Eigen::Index>(k);
    const std::vector<double>& row = ply.rows[k];
    size_t c = 0;
    const Eigen::Vector3d world = p.positions.col(i) + p.origin;
    ASSERT_GE(row.size(), 3u);
    for (int d = 0; d < 3; ++d) {
      EXPECT_EQ(row[c++], world[d]) << "coordinate " << d;
    }
    if (p.HasNormals()) {
      for (int d = 0; d < 3; ++d) {
        EXPECT_EQ(static_cast<float>(row[c++]), p.normals(d, i));
      }
    }
    if (p.HasColors()) {
      for (int d = 0; d < 3; ++d) {
        EXPECT_EQ(row[c++], static_cast<double>(p.colors(d, i)));
      }
    }
    if (p.HasIntensities()) {
      EXPECT_EQ(static_cast<float>(row[c++]), p.intensities(i));
    }
    if (p.HasLabels()) {
      EXPECT_EQ(row[c++], static_cast<double>(p.labels(i)));
    }
    EXPECT_EQ(c, row.size());
  }
}

TEST(PlyTest, AsciiAllAttributesParsesBack) {
  const PointSet p = MakeFullSet();
  ASSERT_TRUE(p.Check().ok());
  const std::string text = PointSetToPly(p, /*binary=*/false);
  const ParsedPly ply = Parse(text);
  EXPECT_EQ(ply.format, "ascii");
  EXPECT_EQ(ply.vertex_count, 5u);
  EXPECT_EQ(Names(ply), kFullProperties);
  ExpectRowsMatch(ply, p);
}

TEST(PlyTest, BinaryAllAttributesExactSizeAndDecodes) {
  const PointSet p = MakeFullSet();
  const std::string bin = PointSetToPly(p, /*binary=*/true);
  const ParsedPly ply = Parse(bin);
  EXPECT_EQ(ply.format, "binary_little_endian");
  EXPECT_EQ(ply.vertex_count, 5u);
  EXPECT_EQ(Names(ply), kFullProperties);
  // 3 doubles + 3 floats + 3 uchars + float + int = 24 + 12 + 3 + 4 + 4.
  EXPECT_EQ(bin.size(), ply.header_size + 5u * 47u);
  EXPECT_EQ(bin.substr(ply.header_size - 11, 11), "end_header\n");
  ExpectRowsMatch(ply, p);
}

TEST(PlyTest, PositionsOnly) {
  PointSet p;
  p.positions.resize(3, 3);
  p.positions << 1.0, -2.0, 0.125,  //
      4.5, 5.0, -6.75,              //
      1e-300, 1e300, -0.0;
  for (bool binary : {false, true}) {
    SCOPED_TRACE(binary ? "binary" : "ascii");
    const std::string out = PointSetToPly(p, binary);
    const ParsedPly ply = Parse(out);
    EXPECT_EQ(Names(ply),
              std::vector<std::string>({"double x", "double y", "double z"}));
    if (binary) {
      EXPECT_EQ(out.size(), ply.header_size + 3u * 24u);
    }
    ASSERT_EQ(ply.rows.size(), 3u);
    EXPECT_EQ(ply.rows[0], std::vector<double>({1.0, 4.5, 1e-300}));
    EXPECT_EQ(ply.rows[1], std::vector<double>({-2.0, 5.0, 1e300}));
    EXPECT_EQ(ply.rows[2], std::vector<double>({0.125, -6.75, -0.0}));
  }
}

TEST(PlyTest, ColoursOnlyBinaryRecordSize) {
  PointSet p;
  p.positions.setZero(3, 4);
  p.colors.resize(3, 4);
  p.colors << 0, 1, 254, 255,  //
      10, 20, 30, 40,          //
      255, 128, 64, 0;
  const std::string out = PointSetToPly(p, true);
  const ParsedPly ply = Parse(out);
  EXPECT_EQ(Names(ply), std::vector<std::string>(
                            {"double x", "double y", "double z", "uchar red",
                             "uchar green", "uchar blue"}));
  EXPECT_EQ(out.size(), ply.header_size + 4u * 27u);
  ExpectRowsMatch(ply, p);
  ASSERT_EQ(ply.rows.size(), 4u);
  EXPECT_EQ(ply.rows[3][3], 255.0);
  EXPECT_EQ(ply.rows[3][5], 0.0);
}

TEST(PlyTest, LabelsAndIntensitiesWithoutNormals) {
  PointSet p;
  p.positions.setOnes(3, 2);
  p.intensities.resize(2);
  p.intensities << 0.5f, -1e-7f;
  p.labels.resize(2);
  p.labels << -2147483647 - 1, 2147483647;
  const std::vector<std::string> names = {"double x", "double y", "double z",
                                          "float intensity", "int label"};
  for (bool binary : {false, true}) {
    SCOPED_TRACE(binary ? "binary" : "ascii");
    const std::string out = PointSetToPly(p, binary);
    const ParsedPly ply = Parse(out);
    EXPECT_EQ(Names(ply), names);
    if (binary) {
      EXPECT_EQ(out.size(), ply.header_size + 2u * 32u);
    }
    ExpectRowsMatch(ply, p);
  }
}

TEST(PlyTest, EmptyPointSet) {
  const PointSet p;
  for (bool binary : {false, true}) {
    SCOPED_TRACE(binary ? "binary" : "ascii");
    const std::string out = PointSetToPly(p, binary);
    const ParsedPly ply = Parse(out);
    EXPECT_EQ(ply.vertex_count, 0u);
    EXPECT_EQ(out.size(), ply.header_size);
    EXPECT_TRUE(ply.rows.empty());
  }
}

TEST(PlyTest, CommentsAppearInTheHeader) {
  const PointSet p = MakeFullSet();
  const std::vector<std::string> comments = {"source: herz-jesus-p8",
                                             "crs EPSG:32632"};
  for (bool binary : {false, true}) {
    SCOPED_TRACE(binary ? "binary" : "ascii");
    const std::string out = PointSetToPly(p, binary, comments);
    const ParsedPly ply = Parse(out);
    // Our comments, in order (other comments may precede them).
    ASSERT_GE(ply.comments.size(), 2u);
    std::vector<std::string> last(ply.comments.end() - 2, ply.comments.end());
    EXPECT_EQ(last, comments);
    const std::string header = out.substr(0, ply.header_size);
    EXPECT_NE(header.find("\ncomment source: herz-jesus-p8\n"),
              std::string::npos)
        << header;
    EXPECT_NE(header.find("\ncomment crs EPSG:32632\n"), std::string::npos)
        << header;
    // Comments come before the element declaration.
    EXPECT_LT(header.find("comment crs"), header.find("element vertex"));
    ExpectRowsMatch(ply, p);
  }
}

TEST(PlyTest, WorldCoordinatesIndependentOfOrigin) {
  PointSet a = MakeFullSet();
  PointSet b = a;
  b.positions.colwise() += b.origin;
  b.origin.setZero();
  // Same world points: the body values agree to rounding of the shift.
  const ParsedPly pa = Parse(PointSetToPly(a, true));
  const ParsedPly pb = Parse(PointSetToPly(b, true));
  ASSERT_EQ(pa.rows.size(), pb.rows.size());
  for (size_t i = 0; i < pa.rows.size(); ++i) {
    for (int d = 0; d < 3; ++d) {
      EXPECT_NEAR(pa.rows[i][d], pb.rows[i][d], 1e-6);
    }
  }
  // And the world coordinates are written, not the origin-relative ones.
  EXPECT_GT(pa.rows[0][1], 5e6);
}

}  // namespace
}  // namespace percept
