// `percept align`, `percept segment` and the cloud stages through the CLI,
// on synthetic clouds written by the test (known motion or labels, so exact
// ground truth), and on the Stanford bunny scans when ../shared/datasets is
// present.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "bunny_data.h"
#include "integration/run_util.h"
#include "percept/core/atomic_file.h"
#include "percept/cloud/io.h"
#include "percept/core/ply.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using testing::Process;
using testing::RunPercept;

const std::string kShared = PERCEPT_SHARED_DATASETS;

std::string FreshDir(const std::string& tag) {
  const std::string dir =
      (fs::path(::testing::TempDir()) / ("align_" + tag)).lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// A non-symmetric smooth surface patch of about 0.3 m, 1 cm sampling, with
// a bump so that no sliding motion fits it.
PointSet Surface(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  PointSet p;
  p.positions.resize(3, 6000);
  for (Eigen::Index i = 0; i < p.positions.cols(); ++i) {
    const double x = u(*rng), y = u(*rng);
    const double z = 0.05 * std::sin(12 * x) * std::cos(9 * y) + 0.04 * std::exp(-60 * (x * x + (y - 0.05) * (y - 0.05))) + 0.2 * x * y;
    p.positions.col(i) << x, y, z;
  }
  return p;
}

Eigen::Matrix4d Motion(double deg, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = Eigen::AngleAxisd(deg * M_PI / 180, axis.normalized()).toRotationMatrix();
  m.topRightCorner<3, 1>() = t;
  return m;
}

PointSet Apply(const PointSet& p, const Eigen::Matrix4d& m) {
  PointSet out = p;
  out.positions = (m.topLeftCorner<3, 3>() * p.positions).colwise() + m.topRightCorner<3, 1>();
  return out;
}

void WritePly(const std::string& path, const PointSet& p) {
  ASSERT_TRUE(WriteFileAtomic(path, PointSetToPly(p, true)).ok());
}

// The 16 numbers of a 4x4 text file, '#' lines skipped (read independently
// of the code under test).
Eigen::Matrix4d ReadMatrix(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::vector<double> v;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    double x;
    while (ls >> x) v.push_back(x);
  }
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  EXPECT_EQ(v.size(), 16u) << path;
  for (size_t i = 0; i < 16 && i < v.size(); ++i) m(static_cast<int>(i / 4), static_cast<int>(i % 4)) = v[i];
  return m;
}

double RotationDeg(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  const Eigen::Matrix3d d = a.topLeftCorner<3, 3>() * b.topLeftCorner<3, 3>().transpose();
  return std::acos(std::clamp((d.trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
}
double TranslationM(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  return (a.topRightCorner<3, 1>() - b.topRightCorner<3, 1>()).norm();
}

TEST(AlignCli, RecoversAKnownMotion) {
  const std::string dir = FreshDir("known");
  std::mt19937_64 rng(7);
  const PointSet target = Surface(&rng);
  // The source is the target seen from a pose 6 degrees and 15 mm away:
  // p_target = T p_source, so p_source = T^-1 p_target.
  const Eigen::Matrix4d truth = Motion(6, {1, 2, 3}, {0.01, -0.005, 0.01});
  WritePly(dir + "/target.ply", target);
  WritePly(dir + "/source.ply", Apply(target, truth.inverse()));
  const auto r = RunPercept({"align", "--source", dir + "/source.ply", "--target",
                             dir + "/target.ply", "--max-distance", "0.05", "--out",
                             dir + "/T.txt", "--aligned-out", dir + "/aligned.pcd"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  const Eigen::Matrix4d t = ReadMatrix(dir + "/T.txt");
  // Noise-free and fully overlapping: the motion is recovered to numerical precision.
  EXPECT_LT(RotationDeg(t, truth), 1e-3);
  EXPECT_LT(TranslationM(t, truth), 1e-5);
  EXPECT_NE(r.out.find("fitness 1"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(dir + "/aligned.pcd"));
}

TEST(AlignCli, NonOverlappingCloudsFailAndWriteNothing) {
  const std::string dir = FreshDir("apart");
  std::mt19937_64 rng(8);
  const PointSet target = Surface(&rng);
  WritePly(dir + "/target.ply", target);
  WritePly(dir + "/source.ply", Apply(target, Motion(0, {0, 0, 1}, {5, 0, 0})));
  const auto r = RunPercept({"align", "--source", dir + "/source.ply", "--target",
                             dir + "/target.ply", "--max-distance", "0.05", "--out",
                             dir + "/T.txt"});
  EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
  EXPECT_NE(r.err.find("alignment failed"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/T.txt"));
}

TEST(AlignCli, BadArgumentsAndBadFiles) {
  const std::string dir = FreshDir("bad");
  auto run = [&](std::vector<std::string> args) { return RunPercept(args); };
  // Usage errors: exit 2.
  EXPECT_EQ(run({"align", "--target", dir + "/t.ply", "--out", dir + "/T.txt"}).exit_code, 2);
  const auto missing = run({"align", "--source", dir + "/nope.ply", "--target", dir + "/nope.ply",
                            "--out", dir + "/T.txt"});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.err.find("nope.ply: no such file"), std::string::npos) << missing.err;
  std::ofstream(dir + "/corrupt.ply") << "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n";
  std::mt19937_64 rng(9);
  WritePly(dir + "/good.ply", Surface(&rng));
  EXPECT_EQ(run({"align", "--source", dir + "/good.ply", "--target", dir + "/good.ply", "--init",
                 "bogus", "--out", dir + "/T.txt"})
                .exit_code,
            2);
  // A corrupt file is a runtime failure (exit 1) naming the file.
  const auto corrupt = run({"align", "--source", dir + "/corrupt.ply", "--target",
                            dir + "/good.ply", "--out", dir + "/T.txt"});
  EXPECT_EQ(corrupt.exit_code, 1) << corrupt.err;
  EXPECT_NE(corrupt.err.find("corrupt.ply"), std::string::npos) << corrupt.err;
  EXPECT_FALSE(fs::exists(dir + "/T.txt"));
}

TEST(AlignCli, WarnsWhenUnitsLookMismatched) {
  const std::string dir = FreshDir("units");
  std::mt19937_64 rng(14);
  const PointSet target = Surface(&rng);
  PointSet mm = target;
  mm.positions *= 1000;  // the same part written in millimetres
  WritePly(dir + "/target.ply", target);
  WritePly(dir + "/source_mm.ply", mm);
  const auto r = RunPercept({"align", "--source", dir + "/source_mm.ply", "--target",
                             dir + "/target.ply", "--out", dir + "/T.txt"});
  EXPECT_NE(r.err.find("same units"), std::string::npos) << r.err;
  EXPECT_EQ(r.exit_code, 1) << "a 1000x scale cannot be aligned rigidly: " << r.out;
  EXPECT_FALSE(fs::exists(dir + "/T.txt"));
}

// Stanford bunny, from identity (the scans are about 45 degrees apart):
// global registration, then point-to-plane ICP, through the CLI. Ground
// truth from bun.conf via scan_to_common_4x4.txt (p_common = M p_scan).
std::map<std::string, Eigen::Matrix4d> BunnyPoses() {
  return test::ReadBunnyScanToCommon(kShared + "/3d/bunny/scan_to_common_4x4.txt");
}

TEST(AlignCli, BunnyGlobalThenIcpFromIdentity) {
  const std::string bunny = kShared + "/3d/bunny";
  if (!fs::exists(bunny + "/bun045.ply")) GTEST_SKIP() << "no " << bunny << " (shared dataset absent)";
  const auto poses = BunnyPoses();
  ASSERT_TRUE(poses.count("bun045") && poses.count("bun000"))
      << "cannot parse scan_to_common_4x4.txt";
  const Eigen::Matrix4d truth = poses.at("bun000").inverse() * poses.at("bun045");
  const std::string dir = FreshDir("bunny");
  const auto r = RunPercept({"align", "--source", bunny + "/bun045.ply", "--target",
                             bunny + "/bun000.ply", "--init", "global", "--max-distance", "0.002",
                             "--out", dir + "/T.txt"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  const Eigen::Matrix4d t = ReadMatrix(dir + "/T.txt");
  EXPECT_LT(RotationDeg(t, truth), 0.5) << r.out;
  EXPECT_LT(TranslationM(t, truth), 0.002) << r.out;
}

// Several scans with no pose (`--scans`): the six bunny scans around the
// vertical, each matched to the one before from a global registration,
// loop closures between every overlapping pair, the pose graph with bun000
// fixed. poses.txt against bun.conf relative to bun000.
TEST(AlignCli, ScansWithoutPosesAlignTheBunnyRing) {
  const std::string bunny = kShared + "/3d/bunny";
  if (!fs::exists(bunny + "/bun045.ply")) GTEST_SKIP() << "no " << bunny << " (shared dataset absent)";
  const auto poses = BunnyPoses();
  const std::string dir = FreshDir("scans");
  const std::vector<std::string> names = {"bun000", "bun045", "bun090", "bun180", "bun270", "bun315"};
  fs::create_directories(dir + "/scans");
  for (const std::string& n : names) fs::create_symlink(bunny + "/" + n + ".ply", dir + "/scans/" + n + ".ply");
  const auto r = RunPercept({"align", "--scans", dir + "/scans", "--voxel", "0.001", "--max-distance",
                             "0.002", "--out", dir + "/out"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  for (const char* f : {"poses.txt", "graph.g2o", "merged.ply", "scans.json"}) {
    EXPECT_TRUE(fs::exists(dir + "/out/" + f)) << f;
  }
  EXPECT_EQ(r.out.find("disconnected"), std::string::npos) << r.out;
  std::ifstream in(dir + "/out/poses.txt");
  std::string line;
  std::map<std::string, Eigen::Matrix4d> found;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string name;
    double tx, ty, tz, qx, qy, qz, qw;
    ASSERT_TRUE(static_cast<bool>(ls >> name >> tx >> ty >> tz >> qx >> qy >> qz >> qw)) << line;
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    m.topRightCorner<3, 1>() << tx, ty, tz;
    found[name] = m;
  }
  ASSERT_EQ(found.size(), names.size()) << r.out;
  double worst_deg = 0, worst_m = 0;
  for (const std::string& n : names) {
    ASSERT_TRUE(found.count(n)) << n;
    const Eigen::Matrix4d truth = poses.at("bun000").inverse() * poses.at(n);
    worst_deg = std::max(worst_deg, RotationDeg(found.at(n), truth));
    worst_m = std::max(worst_m, TranslationM(found.at(n), truth));
  }
  std::printf("[ measured ] bunny ring without poses: worst %.3f deg, %.3f mm\n", worst_deg,
              1000 * worst_m);
  // Measured 2026-12-23: worst 0.375 degrees and 0.70 mm (the translation of
  // pose * truth^-1, at the scanner origin about 0.2 m from the bunny).
  EXPECT_LT(worst_deg, 0.5);
  EXPECT_LT(worst_m, 0.001);
}

TEST(AlignCli, ScanFolderArgumentsAreChecked) {
  const std::string dir = FreshDir("scans_bad");
  fs::create_directories(dir + "/scans");
  std::mt19937_64 rng(3);
  WritePly(dir + "/scans/a.ply", Surface(&rng));
  WritePly(dir + "/scans/b.ply", Surface(&rng));
  std::ofstream(dir + "/poses.txt") << "a 0 0 0 0 0 0 1\nb 0 0 0 0 0 0 1\n";
  const std::string scans = dir + "/scans", out = dir + "/out";
  struct Case {
    std::vector<std::string> args;
    std::string says;
  };
  const std::vector<Case> cases = {
      {{"--scans", scans, "--source", scans + "/a.ply", "--out", out}, "either --source"},
      {{"--scans", scans, "--aligned-out", dir + "/x.ply", "--out", out}, "--aligned-out"},
      {{"--scans", scans, "--method", "gicp", "--out", out}, "point-to-plane"},
      {{"--scans", scans, "--poses", dir + "/poses.txt", "--init", "global", "--out", out},
       "--init global"},
      {{"--scans", dir + "/nope", "--out", out}, "no such folder"},
      {{"--source", scans + "/a.ply", "--target", scans + "/b.ply", "--poses", dir + "/poses.txt",
        "--out", dir + "/T.txt"},
       "go with --scans"},
      {{"--source", scans + "/a.ply", "--out", dir + "/T.txt"}, "--target"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {"align"};
    args.insert(args.end(), c.args.begin(), c.args.end());
    const auto r = RunPercept(args);
    EXPECT_EQ(r.exit_code, 2) << c.says << ": " << r.err;
    EXPECT_NE(r.err.find(c.says), std::string::npos) << r.err;
  }
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(dir + "/T.txt"));
}

PointSet ToPointSet(const std::vector<Eigen::Vector3d>& pts) {
  PointSet cloud;
  cloud.positions.resize(3, static_cast<Eigen::Index>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) cloud.positions.col(static_cast<Eigen::Index>(i)) = pts[i];
  return cloud;
}

// A 1 m table at z = 0 (15000 points) with two 10 cm boxes on it (at
// x = -0.2, 0.1 m high, and x = 0.25, 0.15 m high), 2000 points on each top
// and on one side, the side from `side_base` up.
PointSet TableWithTwoBoxes(uint64_t seed, double side_base) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 15000; ++i) pts.emplace_back(u(rng) - 0.5, u(rng) - 0.5, 0);
  for (const auto& [cx, h] : {std::pair<double, double>{-0.2, 0.1}, {0.25, 0.15}}) {
    for (int i = 0; i < 2000; ++i) {
      pts.emplace_back(cx + 0.1 * u(rng) - 0.05, 0.1 * u(rng) - 0.05, h);
      pts.emplace_back(cx + 0.05, 0.1 * u(rng) - 0.05, side_base + u(rng) * (h - side_base));
    }
  }
  return ToPointSet(pts);
}

TEST(SegmentCli, TableTopFindsTheBoxesOnATable) {
  const std::string dir = FreshDir("segment");
  // Seen from z = 1.5; the sides stop 12 mm above the table.
  WritePly(dir + "/scene.ply", TableWithTwoBoxes(10, 0.012));
  const auto r = RunPercept({"segment", "--cloud", dir + "/scene.ply", "--out", dir + "/out"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/out/segments.json");
  ASSERT_TRUE(in) << "no segments.json";
  const nlohmann::json doc = nlohmann::json::parse(in);
  ASSERT_EQ(doc["segments"].size(), 3u) << doc.dump(1);  // the table, then two boxes
  EXPECT_EQ(doc["segments"][0]["points"], 15000);
  EXPECT_EQ(doc["segments"][1]["points"], 4000);
  EXPECT_EQ(doc["segments"][2]["points"], 4000);
  // The taller box (x = 0.25) has the larger centroid height.
  EXPECT_GT(doc["segments"][1]["centroid"][2].get<double>() + doc["segments"][2]["centroid"][2].get<double>(), 0.1);
  for (const char* f : {"labelled.ply", "segment_001.ply", "segment_002.ply", "segment_003.ply"}) {
    EXPECT_TRUE(fs::exists(dir + "/out/" + f)) << f;
  }
  EXPECT_NE(r.out.find("2 objects"), std::string::npos) << r.out;
  // A cloud that is not there: usage error.
  EXPECT_EQ(RunPercept({"segment", "--cloud", dir + "/none.ply", "--out", dir + "/o2"}).exit_code, 2);
}

// Region growing through the CLI: a table with two boxes on it, touching,
// comes apart at the edges into the table, the box tops and their sides.
TEST(SegmentCli, RegionGrowingSplitsTheTableFromTheBoxTops) {
  const std::string dir = FreshDir("segment_regions");
  WritePly(dir + "/scene.ply", TableWithTwoBoxes(12, 0));  // the sides reach the table
  const auto r = RunPercept({"segment", "--cloud", dir + "/scene.ply", "--out", dir + "/out",
                             "--method", "region_growing"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/out/segments.json");
  ASSERT_TRUE(in) << "no segments.json";
  const nlohmann::json doc = nlohmann::json::parse(in);
  EXPECT_EQ(doc["method"], "region_growing");
  ASSERT_GE(doc["segments"].size(), 3u) << doc.dump(1);
  // The table comes first, flat at z = 0, without the boxes (its 15000
  // points, less those within a neighbourhood of the boxes' feet).
  const auto& table = doc["segments"][0];
  EXPECT_LT(std::abs(table["centroid"][2].get<double>()), 1e-3);
  EXPECT_LE(table["points"].get<int>(), 15000);
  EXPECT_GE(table["points"].get<int>(), 13000);
  // Each box top is a segment of its own, at its height.
  for (double h : {0.1, 0.15}) {
    bool found = false;
    for (const auto& seg : doc["segments"]) {
      if (std::abs(seg["centroid"][2].get<double>() - h) < 1e-3 &&
          seg["bbox_max"][2].get<double>() - seg["bbox_min"][2].get<double>() < 1e-3) {
        found = true;
      }
    }
    EXPECT_TRUE(found) << "no flat segment at z = " << h << ": " << doc.dump(1);
  }
}

// EM planes through the CLI: the floor and a table top are one family of
// parallel planes, the wall another.
TEST(SegmentCli, EmPlanesNameTheirFamilies) {
  const std::string dir = FreshDir("segment_em");
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.002);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 8000; ++i) pts.emplace_back(2 * u(rng), 2 * u(rng), noise(rng));
  for (int i = 0; i < 3000; ++i) pts.emplace_back(0.5 + u(rng), 0.5 + 0.5 * u(rng), 0.7 + noise(rng));
  for (int i = 0; i < 5000; ++i) pts.emplace_back(noise(rng), 2 * u(rng), 2 * u(rng));
  WritePly(dir + "/room.ply", ToPointSet(pts));
  const auto r = RunPercept({"segment", "--cloud", dir + "/room.ply", "--out", dir + "/out", "--method",
                             "em_planes", "--min-cluster-size", "1000"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/out/segments.json");
  const nlohmann::json doc = nlohmann::json::parse(in);
  ASSERT_EQ(doc["segments"].size(), 3u) << doc.dump(1);
  int floor = -1, table = -1, wall = -1;
  for (const auto& s : doc["segments"]) {
    const auto& n = s["plane"];
    ASSERT_TRUE(s.contains("family"));
    if (std::abs(n[2].get<double>()) > 0.999) {
      (std::abs(s["centroid"][2].get<double>()) < 0.01 ? floor : table) = s["family"];
    } else if (std::abs(n[0].get<double>()) > 0.999) {
      wall = s["family"];
    }
  }
  EXPECT_GE(floor, 0);
  EXPECT_EQ(floor, table);
  EXPECT_GE(wall, 0);
  EXPECT_NE(wall, floor);
}

// Min-cut through the CLI: the box under the seed is the object, the table
// and the other box are background; a missing seed is a usage error.
TEST(SegmentCli, MinCutTakesTheBoxUnderTheSeed) {
  const std::string dir = FreshDir("segment_min_cut");
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Eigen::Vector3d> pts;
  std::vector<char> first_box;
  for (int i = 0; i < 15000; ++i) {
    const Eigen::Vector3d q(u(rng) - 0.5, u(rng) - 0.5, 0);
    if (std::abs(q.x() + 0.2) < 0.05 && std::abs(q.y()) < 0.05) continue;  // under the first box
    pts.push_back(q);
    first_box.push_back(0);
  }
  for (const auto& [cx, h] : {std::pair<double, double>{-0.2, 0.1}, {0.25, 0.15}}) {
    for (int i = 0; i < 2000; ++i) {
      pts.emplace_back(cx + 0.1 * u(rng) - 0.05, 0.1 * u(rng) - 0.05, h);
      pts.emplace_back(cx + 0.05, 0.1 * u(rng) - 0.05, u(rng) * h);
      pts.emplace_back(cx - 0.05, 0.1 * u(rng) - 0.05, u(rng) * h);
      for (int k = 0; k < 3; ++k) first_box.push_back(cx < 0);
    }
  }
  WritePly(dir + "/scene.ply", ToPointSet(pts));
  const auto r = RunPercept({"segment", "--cloud", dir + "/scene.ply", "--out", dir + "/out",
                             "--method", "min_cut", "--seed", "-0.2,0,0.1", "--radius", "0.1"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/out/segments.json");
  ASSERT_TRUE(in) << "no segments.json";
  const nlohmann::json doc = nlohmann::json::parse(in);
  EXPECT_EQ(doc["labels"], "1 object, 2 background");
  ASSERT_EQ(doc["segments"].size(), 2u) << doc.dump(1);
  // The object's points, read back from labelled.ply's labels, against the truth.
  auto labelled = cloud::ReadCloud(dir + "/out/labelled.ply");
  ASSERT_TRUE(labelled.ok()) << labelled.status().ToString();
  ASSERT_EQ(labelled->labels.size(), static_cast<Eigen::Index>(pts.size()));
  size_t tp = 0, object = 0, truth = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    const bool in_object = labelled->labels(static_cast<Eigen::Index>(i)) == 1;
    object += in_object;
    truth += first_box[i];
    tp += in_object && first_box[i];
  }
  const double precision = static_cast<double>(tp) / std::max<size_t>(1, object);
  const double recall = static_cast<double>(tp) / static_cast<double>(truth);
  std::printf("min-cut CLI: precision %.3f, recall %.3f\n", precision, recall);
  EXPECT_GT(precision, 0.95);
  EXPECT_GT(recall, 0.9);
  EXPECT_NE(r.out.find("object "), std::string::npos) << r.out;

  const auto no_seed = RunPercept({"segment", "--cloud", dir + "/scene.ply", "--out", dir + "/o2",
                                   "--method", "min_cut"});
  EXPECT_EQ(no_seed.exit_code, 2);
  EXPECT_NE(no_seed.err.find("--method min_cut needs --seed x,y,z"), std::string::npos) << no_seed.err;
}

// The float properties of a binary little-endian PLY by name (read
// independently of the code under test).
std::map<std::string, std::vector<double>> ReadPlyColumns(const std::string& path) {
  const std::string bytes = Process::Slurp(path);
  const size_t end = bytes.find("end_header\n");
  std::map<std::string, std::vector<double>> out;
  if (end == std::string::npos) return out;
  std::istringstream header(bytes.substr(0, end));
  std::vector<std::pair<std::string, std::string>> props;  // type, name
  size_t count = 0;
  for (std::string line; std::getline(header, line);) {
    std::istringstream l(line);
    std::string word, type, name;
    l >> word;
    if (word == "element") l >> name >> count;
    if (word == "property" && (l >> type >> name)) props.emplace_back(type, name);
  }
  const std::map<std::string, size_t> size = {{"double", 8}, {"float", 4}, {"uchar", 1}, {"int", 4}};
  size_t record = 0;
  for (const auto& [type, name] : props) record += size.at(type);
  const char* data = bytes.data() + end + 11;
  for (size_t i = 0; i < count; ++i) {
    size_t at = i * record;
    for (const auto& [type, name] : props) {
      double v = 0;
      if (type == "double") {
        std::memcpy(&v, data + at, 8);
      } else if (type == "float") {
        float f;
        std::memcpy(&f, data + at, 4);
        v = f;
      }
      out[name].push_back(v);
      at += size.at(type);
    }
  }
  return out;
}

double MedianOf(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// The attributes stage on a sphere of radius 0.5 (k1 = k2 = 2, K = 4, H = 2
// with outward normals) and a cylinder of radius 0.25 (k1 = 4, k2 = 0, K = 0,
// H = 2, k1 across the axis).
TEST(AttributesStage, CurvaturesOfASphereAndACylinder) {
  const std::string dir = FreshDir("attributes");
  std::mt19937_64 rng(15);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  PointSet sphere, cylinder;
  sphere.positions.resize(3, 20000);
  sphere.normals.resize(3, 20000);
  cylinder.positions.resize(3, 20000);
  cylinder.normals.resize(3, 20000);
  for (Eigen::Index i = 0; i < 20000; ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    sphere.positions.col(i) = 0.5 * d;
    sphere.normals.col(i) = d.cast<float>();
    const double a = 2 * M_PI * u(rng);
    cylinder.positions.col(i) << 0.25 * std::cos(a), 0.25 * std::sin(a), u(rng);
    cylinder.normals.col(i) << static_cast<float>(std::cos(a)), static_cast<float>(std::sin(a)), 0.f;
  }
  WritePly(dir + "/sphere.ply", sphere);
  WritePly(dir + "/cylinder.ply", cylinder);
  struct Expect {
    const char* name;
    double k1, k2, gaussian, mean;
  };
  for (const Expect& e : {Expect{"sphere", 2, 2, 4, 2}, Expect{"cylinder", 4, 0, 0, 2}}) {
    SCOPED_TRACE(e.name);
    const std::string config = dir + "/" + e.name + ".yaml";
    std::ofstream(config) << "version: 1\nstages:\n  - load_cloud: {path: " << dir << "/" << e.name
                          << ".ply}\n  - attributes: {k: 40}\n";
    const auto r = RunPercept({"run", config, "--workspace", dir + "/ws_" + e.name});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto cols = ReadPlyColumns(dir + "/ws_" + e.name + "/attributes/attributes.ply");
    for (const char* name : {"x", "nx", "k1", "k2", "gaussian_curvature", "mean_curvature", "k1_dir_z"}) {
      ASSERT_EQ(cols.count(name), 1u) << name;
      ASSERT_EQ(cols.at(name).size(), 20000u) << name;
    }
    // Within 5% of the largest curvature (sampling noise of the quadric fit).
    const double tol = 0.05 * e.k1;
    EXPECT_NEAR(MedianOf(cols.at("k1")), e.k1, tol);
    EXPECT_NEAR(MedianOf(cols.at("k2")), e.k2, tol);
    EXPECT_NEAR(MedianOf(cols.at("gaussian_curvature")), e.gaussian, 2 * tol * e.k1);
    EXPECT_NEAR(MedianOf(cols.at("mean_curvature")), e.mean, tol);
    if (std::string(e.name) == "cylinder") {
      std::vector<double> axial;  // |k1 direction . axis|: 0 across the axis
      for (double z : cols.at("k1_dir_z")) axial.push_back(std::abs(z));
      EXPECT_LT(MedianOf(axial), 0.05);
    }
  }
}

TEST(CompareCli, FindsABumpAfterAlignment) {
  const std::string dir = FreshDir("compare");
  std::mt19937_64 rng(11);
  const PointSet reference = Surface(&rng);
  // The test part: the reference resampled, with a 4 mm bump where x > 0.1,
  // and moved by a small misplacement that compare must undo.
  std::mt19937_64 rng2(12);
  PointSet test = Surface(&rng2);
  size_t bump = 0;
  for (Eigen::Index i = 0; i < test.positions.cols(); ++i) {
    if (test.positions(0, i) > 0.1) {
      test.positions(2, i) += 0.004;
      ++bump;
    }
  }
  WritePly(dir + "/reference.ply", reference);
  WritePly(dir + "/test.ply", Apply(test, Motion(1.5, {0, 1, 1}, {0.003, 0.002, -0.002})));
  const auto r = RunPercept({"compare", "--test", dir + "/test.ply", "--reference",
                             dir + "/reference.ply", "--out", dir + "/out"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/out/stats.json");
  ASSERT_TRUE(in);
  const nlohmann::json stats = nlohmann::json::parse(in);
  EXPECT_TRUE(stats["signed"].get<bool>());
  EXPECT_EQ(stats["points"], test.size());
  // The alignment ignores the defect: the rest conforms to well under 0.2 mm
  // at the median (the clouds are two samplings of one surface), and the
  // bump, a sixth of the points, shows at nearly its 4 mm along the normal.
  EXPECT_LT(stats["median_abs_m"].get<double>(), 0.0002) << stats.dump();
  EXPECT_GT(stats["p95_abs_m"].get<double>(), 0.003) << stats.dump();
  EXPECT_GT(stats["max_abs_m"].get<double>(), 0.0035) << stats.dump();
  EXPECT_LT(stats["max_abs_m"].get<double>(), 0.0045) << stats.dump();
  EXPECT_GT(bump, test.size() / 8);
  for (const char* f : {"deviations.ply", "histogram.png", "stats.json", "transform.txt"}) {
    EXPECT_TRUE(fs::exists(dir + "/out/" + f)) << f;
  }
  const std::string png = Process::Slurp(dir + "/out/histogram.png");
  EXPECT_EQ(png.substr(1, 3), "PNG");
}

TEST(CloudConfigs, FitPrimitivesStageFindsASphere) {
  const std::string dir = FreshDir("primitives");
  std::mt19937_64 rng(13);
  std::normal_distribution<double> g(0, 1);
  // A sphere of radius 0.2 m far from the origin (local-origin handling), 0.3 mm noise.
  const Eigen::Vector3d centre(5e5, 2e5, 30);
  PointSet sphere;
  sphere.positions.resize(3, 4000);
  for (Eigen::Index i = 0; i < 4000; ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    sphere.positions.col(i) = centre + (0.2 + 0.0003 * g(rng)) * d;
  }
  WritePly(dir + "/sphere.ply", sphere);
  std::ofstream(dir + "/fit.yaml") << "version: 1\nstages:\n  - load_cloud: {path: sphere.ply}\n"
                                      "  - fit_primitives: {shape: sphere, distance: 0.002}\n";
  const auto r = RunPercept({"run", dir + "/fit.yaml", "--workspace", dir + "/ws"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/ws/fit_primitives/primitives.json");
  ASSERT_TRUE(in);
  const nlohmann::json fit = nlohmann::json::parse(in);
  EXPECT_NEAR(fit["radius_m"].get<double>(), 0.2, 0.0002);
  for (int d = 0; d < 3; ++d) EXPECT_NEAR(fit["center"][d].get<double>(), centre(d), 0.0002) << d;
  EXPECT_GT(fit["inliers"].get<int>(), 3950);
  EXPECT_NEAR(fit["rms_m"].get<double>(), 0.0003, 0.0001);
}

// export_cloud: a cloud written to the workspace as PCD in millimetres
// (ASCII) and as XYZ in metres, read back by hand; a file name that would
// leave the workspace is refused and nothing is published.
TEST(CloudConfigs, ExportCloudWritesPcdAndXyzInTheWorkspace) {
  const std::string dir = FreshDir("export_cloud");
  PointSet cloud;
  cloud.positions.resize(3, 3);
  cloud.positions << 1.0, 2.5, -3.25,  //
      0.5, 0.125, 4.0,                 //
      -2.0, 1.0, 0.75;
  WritePly(dir + "/in.ply", cloud);
  std::ofstream(dir + "/export.yaml")
      << "version: 1\nstages:\n  - load_cloud: {path: in.ply}\n"
         "  - export_cloud: {id: pcd, input: [load_cloud], file: points_mm.pcd, units: mm, "
         "encoding: ascii}\n"
         "  - export_cloud: {id: xyz, input: [load_cloud], file: points.xyz}\n";
  const auto r = RunPercept({"run", dir + "/export.yaml", "--workspace", dir + "/ws"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  // PCD: the header, then one row per point in millimetres.
  std::ifstream pcd(dir + "/ws/points_mm.pcd");
  ASSERT_TRUE(pcd) << "WORKSPACE/points_mm.pcd not published";
  std::string line;
  bool ascii = false;
  size_t declared = 0;
  while (std::getline(pcd, line)) {
    if (line.rfind("POINTS ", 0) == 0) declared = std::stoul(line.substr(7));
    if (line == "DATA ascii") {
      ascii = true;
      break;
    }
  }
  ASSERT_TRUE(ascii);
  EXPECT_EQ(declared, 3u);
  for (Eigen::Index i = 0; i < 3; ++i) {
    double x, y, z;
    ASSERT_TRUE(static_cast<bool>(pcd >> x >> y >> z)) << i;
    EXPECT_NEAR(x, 1000 * cloud.positions(0, i), 1e-3) << i;
    EXPECT_NEAR(y, 1000 * cloud.positions(1, i), 1e-3) << i;
    EXPECT_NEAR(z, 1000 * cloud.positions(2, i), 1e-3) << i;
  }
  // XYZ: a '#' header line, then x y z in metres.
  std::ifstream xyz(dir + "/ws/points.xyz");
  ASSERT_TRUE(xyz);
  ASSERT_TRUE(static_cast<bool>(std::getline(xyz, line)));
  EXPECT_EQ(line.rfind("#", 0), 0u) << line;
  for (Eigen::Index i = 0; i < 3; ++i) {
    double x, y, z;
    ASSERT_TRUE(static_cast<bool>(xyz >> x >> y >> z)) << i;
    EXPECT_DOUBLE_EQ(x, cloud.positions(0, i));
    EXPECT_DOUBLE_EQ(y, cloud.positions(1, i));
    EXPECT_DOUBLE_EQ(z, cloud.positions(2, i));
  }

  std::ofstream(dir + "/bad.yaml") << "version: 1\nstages:\n  - load_cloud: {path: in.ply}\n"
                                      "  - export_cloud: {file: ../escape.pcd}\n";
  const auto bad = RunPercept({"run", dir + "/bad.yaml", "--workspace", dir + "/ws_bad"});
  EXPECT_EQ(bad.exit_code, 2) << bad.out << bad.err;
  EXPECT_NE(bad.err.find("plain file name"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(dir + "/escape.pcd"));
  std::ofstream(dir + "/bad_ext.yaml") << "version: 1\nstages:\n  - load_cloud: {path: in.ply}\n"
                                          "  - export_cloud: {file: points.las}\n";
  const auto ext = RunPercept({"run", dir + "/bad_ext.yaml", "--workspace", dir + "/ws_ext"});
  EXPECT_EQ(ext.exit_code, 2) << ext.out << ext.err;
  EXPECT_NE(ext.err.find(".las"), std::string::npos) << ext.err;
  EXPECT_FALSE(fs::exists(dir + "/ws_ext/points.las"));
}

TEST(CloudConfigs, GroundSegmentationOfAnIsprsSample) {
  const std::string sample = kShared + "/3d/isprs-filtertest/labeled_pcd/samp12.pcd";
  if (!fs::exists(sample)) GTEST_SKIP() << "no " << sample << " (shared dataset absent)";
  const std::string dir = FreshDir("ground");
  std::ofstream(dir + "/ground.yaml")
      << "version: 1\nstages:\n  - load_cloud: {path: " << nlohmann::json(sample).dump()
      << "}\n  - segment: {method: ground, ground_truth_label: 0}\n";
  const auto r = RunPercept({"run", dir + "/ground.yaml", "--workspace", dir + "/ws"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/ws/report.json");
  const nlohmann::json report = nlohmann::json::parse(in);
  const nlohmann::json* m = nullptr;
  for (const auto& s : report["stages"]) {
    if (s["type"] == "segment") m = &s["metrics"];
  }
  ASSERT_NE(m, nullptr);
  // samp12 (urban, 52119 points): total error 2.77% measured (module test);
  // the stage must reproduce it through the pipeline.
  EXPECT_LT((*m)["total_error"].get<double>(), 0.04) << m->dump();
  EXPECT_EQ((*m)["ground_points"].get<size_t>() + (*m)["object_points"].get<size_t>(), 52119u);
  EXPECT_TRUE(fs::exists(dir + "/ws/segment/segments/segment_002.ply"));
}

TEST(CloudConfigs, AlignBunnyConfigRuns) {
  const std::string bunny = kShared + "/3d/bunny";
  if (!fs::exists(bunny + "/bun045.ply")) GTEST_SKIP() << "no " << bunny << " (shared dataset absent)";
  const std::string ws = FreshDir("config");
  const auto r = RunPercept({"run", std::string(PERCEPT_SOURCE_DIR) + "/configs/align-bunny.yaml",
                             "--workspace", ws});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  const auto poses = BunnyPoses();
  const Eigen::Matrix4d truth = poses.at("bun000").inverse() * poses.at("bun045");
  const Eigen::Matrix4d t = ReadMatrix(ws + "/register/transform.txt");
  EXPECT_LT(RotationDeg(t, truth), 0.5);
  EXPECT_LT(TranslationM(t, truth), 0.002);
}

}  // namespace
}  // namespace percept
