// `percept map` through the CLI, on synthetic scans written by the test: a
// closed 8 x 6 x 3 m room with boxes and a pillar (an OccupancyMap built with
// SetBox), scanned by the simulator (a 16-layer lidar, 180 beams: 2880 rays
// per scan, every one hits in a closed room) along an L-shaped path, with
// drifting odometry (SimulateOdometry) and the exact ground truth. Every run
// uses at most 12 scans so that each test takes a few seconds.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "integration/run_util.h"
#include "percept/cloud/io.h"
#include "percept/maps/occupancy_map.h"
#include "percept/maps/scans.h"
#include "percept/maps/simulator.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using testing::Result;
using testing::RunPercept;

constexpr size_t kScans = 12;

std::string FreshDir(const std::string& tag) {
  const std::string dir =
      (fs::path(::testing::TempDir()) / ("mapcli_" + tag)).lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// Occupied (or free) voxels whose centres lie in [lo, hi] (faces at
// multiples of the resolution).
void Box(maps::OccupancyMap* map, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
         maps::Occupancy state) {
  const Eigen::Vector3d h = Eigen::Vector3d::Constant(0.5 * map->resolution());
  map->SetBox(lo + h, hi - h, state);
}

// The room: interior (-3, -2, 0) .. (5, 4, 3), walls, floor and ceiling
// 0.2 m thick, and four obstacles of different sizes so that no motion
// (sliding along a wall, yaw) leaves the scans unchanged.
maps::OccupancyMap MakeRoom() {
  auto map = maps::OccupancyMap::Create(0.1);
  EXPECT_TRUE(map.ok());
  Box(&*map, {-3.2, -2.2, -0.2}, {5.2, 4.2, 3.2}, maps::Occupancy::kOccupied);
  Box(&*map, {-3, -2, 0}, {5, 4, 3}, maps::Occupancy::kFree);
  Box(&*map, {0.5, 1.0, 0}, {1.5, 2.0, 1.2}, maps::Occupancy::kOccupied);    // a box
  Box(&*map, {-1.8, 1.5, 0}, {-1.4, 1.9, 3}, maps::Occupancy::kOccupied);    // a pillar
  Box(&*map, {3.0, -1.6, 0}, {4.0, -1.0, 0.8}, maps::Occupancy::kOccupied);  // a low box
  Box(&*map, {-2.5, -1.8, 0}, {-1.5, -1.2, 2.0}, maps::Occupancy::kOccupied);  // a cupboard
  return std::move(map).value();
}

maps::SensorModel Sensor() {
  maps::SensorModel s = maps::SensorModel::Lidar16();
  s.horizontal_beams = 180;
  s.seed = 5;
  return s;
}

struct Dataset {
  std::vector<maps::Scan> scans;  // sensor frames, exact poses
  std::vector<Rigid3> truth, odometry;
  maps::Scan closet;  // a scan of an unrelated place (a 1.2 m closet)
};

const Dataset& Data() {
  static const Dataset data = [] {
    Dataset d;
    const maps::OccupancyMap room = MakeRoom();
    maps::PathOptions po;
    po.step = 0.7;
    po.max_turn_deg = 45;
    auto path = maps::InterpolatePath({{-1.0, -0.5, 1.0}, {2.5, -0.5, 1.0}, {2.5, 2.8, 1.0}}, po);
    EXPECT_TRUE(path.ok()) << path.status().message();
    if (!path.ok()) return d;
    d.truth = *path;
    EXPECT_GE(d.truth.size(), kScans);
    if (d.truth.size() > kScans) d.truth.resize(kScans);
    auto scans = maps::Simulate(room, d.truth, Sensor());
    EXPECT_TRUE(scans.ok()) << scans.status().message();
    if (!scans.ok()) return d;
    d.scans = std::move(*scans);
    maps::OdometryNoise noise;
    noise.translation_fraction = 0.05;
    noise.yaw_deg_per_metre = 3.0;
    noise.seed = 11;
    d.odometry = maps::SimulateOdometry(d.truth, noise).poses;

    auto closet = maps::OccupancyMap::Create(0.1);
    EXPECT_TRUE(closet.ok());
    Box(&*closet, {-0.8, -0.8, 0.2}, {0.8, 0.8, 1.8}, maps::Occupancy::kOccupied);
    Box(&*closet, {-0.6, -0.6, 0.4}, {0.6, 0.6, 1.6}, maps::Occupancy::kFree);
    auto c = maps::Simulate(*closet, {Rigid3(Eigen::Quaterniond::Identity(), {0.03, 0.02, 1.0})},
                            Sensor());
    EXPECT_TRUE(c.ok()) << c.status().message();
    if (c.ok()) d.closet = std::move(c->front());
    return d;
  }();
  return data;
}

void WriteScan(const std::string& path, const PointSet& points) {
  const Status s = cloud::WriteCloud(path, points);
  ASSERT_TRUE(s.ok()) << s.message();
}

// dir/<name>.ply for every scan.
void WriteScans(const std::string& dir, const std::vector<maps::Scan>& scans) {
  fs::create_directories(dir);
  for (const maps::Scan& s : scans) WriteScan(dir + "/" + s.name + ".ply", s.points);
}

void WritePoses(const std::string& path, const std::vector<maps::Scan>& scans,
                const std::vector<Rigid3>& poses) {
  std::vector<maps::PoseEntry> entries;
  for (size_t k = 0; k < scans.size(); ++k) entries.push_back({scans[k].name, poses[k]});
  const Status s = maps::WritePoseFile(path, entries);
  ASSERT_TRUE(s.ok()) << s.message();
}

// A folder "scans" with every scan, odo.txt and gt.txt in `dir`.
void WriteInputs(const std::string& dir) {
  const Dataset& d = Data();
  ASSERT_EQ(d.scans.size(), kScans);
  WriteScans(dir + "/scans", d.scans);
  WritePoses(dir + "/odo.txt", d.scans, d.odometry);
  WritePoses(dir + "/gt.txt", d.scans, d.truth);
}

// A pose file read independently of the code under test: name and the 7
// numbers of each line that is neither blank nor a comment.
struct PoseLine {
  std::string name;
  double v[7];
};
std::vector<PoseLine> ReadPoses(const std::string& path) {
  std::ifstream in(path);
  std::vector<PoseLine> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    PoseLine p;
    ls >> p.name;
    for (double& x : p.v) ls >> x;
    EXPECT_FALSE(ls.fail()) << path << ": " << line;
    out.push_back(p);
  }
  return out;
}

// The text of a pose file written by hand: "# header" then one line per
// scan, so that line numbers and columns are known. `edit(k, fields)` may
// change the 8 fields of scan k's line.
template <class Edit>
std::string PoseText(const std::vector<maps::Scan>& scans, const std::vector<Rigid3>& poses,
                     Edit edit) {
  std::string text = "# name tx ty tz qx qy qz qw\n";
  for (size_t k = 0; k < scans.size(); ++k) {
    const Eigen::Vector3d& t = poses[k].translation;
    const Eigen::Quaterniond& q = poses[k].rotation;
    std::vector<std::string> f = {scans[k].name};
    for (double v : {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()}) {
      char buf[64];
      std::snprintf(buf, sizeof(buf), "%.17g", v);
      f.push_back(buf);
    }
    if (!edit(k, &f)) continue;  // false: leave the line out
    for (size_t i = 0; i < f.size(); ++i) text += (i ? " " : "") + f[i];
    text += "\n";
  }
  return text;
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::string FirstLine(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
}

// A failed run: non-zero, not killed by a signal, no internal error, and no
// result in `out` (absent, or without poses.txt).
void ExpectCleanFailure(const Result& r, const std::string& out) {
  EXPECT_NE(r.exit_code, 0) << r.out << r.err;
  EXPECT_GT(r.exit_code, 0) << "the binary did not run or exit normally: " << r.err;
  EXPECT_LT(r.exit_code, 128) << "crashed (signal " << r.exit_code - 128 << "): " << r.err;
  EXPECT_EQ(r.err.find("internal error"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out + "/poses.txt")) << "a half-written result in " << out;
}

TEST(MapCli, BuildsEveryMapAndBeatsTheOdometry) {
  const auto start = std::chrono::steady_clock::now();
  const std::string dir = FreshDir("success");
  WriteInputs(dir);
  const std::string out = dir + "/out";
  const Result r = RunPercept({"map", "--scans", dir + "/scans", "--poses", dir + "/odo.txt",
                               "--ground-truth", dir + "/gt.txt", "--out", out, "--maps",
                               "occupancy,elevation,mls", "--resolution", "0.1"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  for (const char* f : {"poses.txt", "graph.g2o", "merged.ply", "scans.json",
                        "occupancy_map/map.bt", "occupancy_map/map.ot",
                        "elevation_map/elevation.png", "mls_map/map.mls"}) {
    EXPECT_TRUE(fs::is_regular_file(out + "/" + f)) << f << "\n" << r.out;
    if (fs::is_regular_file(out + "/" + f)) {
      EXPECT_GT(fs::file_size(out + "/" + f), 0u) << f;
    }
  }
  EXPECT_EQ(FirstLine(out + "/graph.g2o").rfind("VERTEX_SE3:QUAT", 0), 0u)
      << FirstLine(out + "/graph.g2o");
  const std::vector<PoseLine> poses = ReadPoses(out + "/poses.txt");
  ASSERT_EQ(poses.size(), kScans);
  for (size_t k = 0; k < kScans; ++k) EXPECT_EQ(poses[k].name, Data().scans[k].name) << k;
  EXPECT_NE(r.out.find("scan_graph: 12 scans"), std::string::npos) << r.out;
  {
    auto merged = cloud::ReadCloud(out + "/merged.ply");
    ASSERT_TRUE(merged.ok()) << merged.status().message();
    EXPECT_GT(merged->size(), 1000u);
  }

  // "ATE <estimate> m (input poses <odometry> m)".
  std::smatch m;
  const std::regex ate(R"(ATE ([0-9.eE+-]+) m \(input poses ([0-9.eE+-]+) m\))");
  ASSERT_TRUE(std::regex_search(r.out, m, ate)) << r.out;
  const double est = std::stod(m[1]), input = std::stod(m[2]);
  std::printf("[ map ] ATE %.4g m, input poses %.4g m\n", est, input);
  EXPECT_LT(est, input) << r.out;
  EXPECT_GT(input, 0.02) << "the odometry should drift visibly: " << r.out;
  EXPECT_LT(est, 0.05) << "ICP in a closed room should be centimetre-accurate: " << r.out;

  // The .bt is one OctoMap's own tools read.
  if (fs::exists("/usr/bin/convert_octree")) {
    const std::string ot = dir + "/converted.ot";
    const int rc = std::system(("/usr/bin/convert_octree '" + out + "/occupancy_map/map.bt' '" +
                                ot + "' > '" + dir + "/convert.log' 2>&1")
                                   .c_str());
    EXPECT_EQ(rc, 0) << testing::Process::Slurp(dir + "/convert.log");
    EXPECT_TRUE(fs::is_regular_file(ot));
  } else {
    std::printf("[ map ] convert_octree not installed (Debian octomap-tools): skipped\n");
  }
  std::printf("[ map ] success run: %.2f s\n", Seconds(start));
}

TEST(MapCli, NoOptimizeKeepsTheInputPoses) {
  const auto start = std::chrono::steady_clock::now();
  const std::string dir = FreshDir("no_optimize");
  WriteInputs(dir);
  const std::string out = dir + "/out";
  const Result r = RunPercept(
      {"map", "--scans", dir + "/scans", "--poses", dir + "/odo.txt", "--out", out, "--no-optimize"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  const std::vector<PoseLine> in = ReadPoses(dir + "/odo.txt"), got = ReadPoses(out + "/poses.txt");
  ASSERT_EQ(got.size(), in.size());
  for (size_t k = 0; k < in.size(); ++k) {
    EXPECT_EQ(got[k].name, in[k].name);
    // The quaternion may come back with the other sign (the same rotation).
    const double sign = got[k].v[6] * in[k].v[6] < 0 ? -1 : 1;
    for (int i = 0; i < 7; ++i) {
      EXPECT_NEAR(got[k].v[i], (i >= 3 ? sign : 1) * in[k].v[i], 1e-12) << k << " field " << i;
    }
  }
  EXPECT_TRUE(fs::is_regular_file(out + "/occupancy_map/map.bt"));
  std::printf("[ map ] --no-optimize: %.2f s\n", Seconds(start));
}

TEST(MapCli, UsageErrorsExitTwo) {
  const auto start = std::chrono::steady_clock::now();
  const std::string dir = FreshDir("usage");
  WriteInputs(dir);
  {
    // A real .graph, so that only the combination of flags is wrong.
    const Status s = maps::WriteScanGraph(dir + "/scans.graph",
                                          {Data().scans.begin(), Data().scans.begin() + 3});
    ASSERT_TRUE(s.ok()) << s.message();
  }
  const std::string out = dir + "/out";
  struct Case {
    const char* what;
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"both --scans and --graph",
       {"--scans", dir + "/scans", "--graph", dir + "/scans.graph"},
       "give exactly one of --scans"},
      {"neither --scans nor --graph", {}, "give exactly one of --scans"},
      {"--scans is missing", {"--scans", dir + "/nowhere"}, dir + "/nowhere: no such folder"},
      {"--maps foo", {"--scans", dir + "/scans", "--maps", "foo"}, "unknown map 'foo'"},
      {"--maps occupancy,foo", {"--scans", dir + "/scans", "--maps", "occupancy,foo"},
       "unknown map 'foo'"},
      {"--poses with --graph",
       {"--graph", dir + "/scans.graph", "--poses", dir + "/odo.txt"},
       "--poses is only read with --scans"},
      {"--poses file missing", {"--scans", dir + "/scans", "--poses", dir + "/none.txt"},
       dir + "/none.txt: no such file"},
      // Found by scan_graph when it runs (InvalidArgument: also exit 2).
      {"--no-optimize without poses", {"--scans", dir + "/scans", "--no-optimize"},
       "optimize: false needs poses"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {"map"};
    args.insert(args.end(), c.args.begin(), c.args.end());
    args.insert(args.end(), {"--out", out});
    const Result r = RunPercept(args);
    EXPECT_EQ(r.exit_code, 2) << c.what << "\n" << r.out << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.what << ": " << r.err;
    EXPECT_FALSE(fs::exists(out + "/poses.txt")) << c.what;
  }
  std::printf("[ map ] usage errors: %.2f s\n", Seconds(start));
}

TEST(MapCli, BadInputFilesAreNamed) {
  const auto start = std::chrono::steady_clock::now();
  const Dataset& d = Data();
  ASSERT_EQ(d.scans.size(), kScans);
  const std::string root = FreshDir("bad_files");
  WriteInputs(root);
  const std::string scans = root + "/scans";
  auto run = [&](const std::string& scan_dir, const std::string& poses, const std::string& tag) {
    const std::string out = root + "/out_" + tag;
    const Result r = RunPercept({"map", "--scans", scan_dir, "--poses", poses, "--out", out});
    ExpectCleanFailure(r, out);
    return r;
  };
  auto write = [](const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary) << text;
  };

  {  // One pose fewer than the scans: the last scan has none.
    const std::string poses = root + "/short.txt";
    write(poses, PoseText(d.scans, d.odometry, [](size_t k, auto*) { return k + 1 != kScans; }));
    const Result r = run(scans, poses, "short");
    EXPECT_NE(r.err.find("short.txt"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("'" + d.scans.back().name + "'"), std::string::npos) << r.err;
  }
  {  // A NaN: line 4 (the header, then scans 0, 1, 2), the tx field.
    const std::string poses = root + "/nan.txt";
    write(poses, PoseText(d.scans, d.odometry, [](size_t k, std::vector<std::string>* f) {
            if (k == 2) (*f)[1] = "nan";
            return true;
          }));
    const Result r = run(scans, poses, "nan");
    const std::string where =
        "nan.txt:4:" + std::to_string(d.scans[2].name.size() + 2);  // 1-based column of tx
    EXPECT_NE(r.err.find(where), std::string::npos) << "expected " << where << " in " << r.err;
  }
  {  // A quaternion of norm 2 (scan 5, line 7).
    const std::string poses = root + "/norm.txt";
    write(poses, PoseText(d.scans, d.odometry, [](size_t k, std::vector<std::string>* f) {
            if (k == 5) {
              for (int i = 4; i < 8; ++i) (*f)[i] = std::to_string(2 * std::stod((*f)[i]));
            }
            return true;
          }));
    const Result r = run(scans, poses, "norm");
    EXPECT_NE(r.err.find("norm.txt:7:"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("norm"), std::string::npos) << r.err;
  }
  {  // An empty PLY (0 vertices) among the scans.
    const std::string dir = root + "/empty_ply";
    WriteScans(dir, d.scans);
    const std::string empty = dir + "/" + d.scans[4].name + ".ply";
    write(empty, "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
                 "property float z\nend_header\n");
    const Result r = run(dir, root + "/odo.txt", "empty_ply");
    EXPECT_NE(r.err.find(d.scans[4].name + ".ply"), std::string::npos) << r.err;
  }
  {  // An empty .xyz (no lines at all) instead of a scan.
    const std::string dir = root + "/empty_xyz";
    WriteScans(dir, d.scans);
    fs::remove(dir + "/" + d.scans[4].name + ".ply");
    write(dir + "/" + d.scans[4].name + ".xyz", "");
    const Result r = run(dir, root + "/odo.txt", "empty_xyz");
    EXPECT_NE(r.err.find(d.scans[4].name + ".xyz"), std::string::npos) << r.err;
  }
  {  // One scan written in millimetres among scans in metres.
    const std::string dir = root + "/mm";
    WriteScans(dir, d.scans);
    PointSet mm = d.scans[6].points;
    mm.positions *= 1000;
    mm.origin *= 1000;
    WriteScan(dir + "/" + d.scans[6].name + ".ply", mm);
    const Result r = run(dir, root + "/odo.txt", "mm");
    EXPECT_NE(r.err.find("other units"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(d.scans[6].name), std::string::npos) << r.err;
  }
  std::printf("[ map ] bad input files: %.2f s\n", Seconds(start));
}

// A hall (24 x 20 x 4 m, two pillars) scanned from 12 poses 1 m apart: longer
// rays than the room's, so that a 0.1 mm map is far beyond any machine's
// memory (about 100 GB by EstimateBytes).
const std::vector<maps::Scan>& HallScans() {
  static const std::vector<maps::Scan> scans = [] {
    auto map = maps::OccupancyMap::Create(0.1);
    EXPECT_TRUE(map.ok());
    Box(&*map, {-10.2, -8.2, -0.2}, {14.2, 12.2, 4.2}, maps::Occupancy::kOccupied);
    Box(&*map, {-10, -8, 0}, {14, 12, 4}, maps::Occupancy::kFree);
    Box(&*map, {2, 3, 0}, {3, 4, 4}, maps::Occupancy::kOccupied);
    Box(&*map, {-4, -3, 0}, {-3.5, -2.5, 4}, maps::Occupancy::kOccupied);
    std::vector<Rigid3> poses;
    for (size_t k = 0; k < kScans; ++k) {
      poses.emplace_back(Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * k, Eigen::Vector3d::UnitZ())),
                         Eigen::Vector3d(-5.0 + 1.0 * k, 0.3, 1.0));
    }
    auto s = maps::Simulate(*map, poses, Sensor());
    EXPECT_TRUE(s.ok()) << s.status().message();
    return s.ok() ? std::move(*s) : std::vector<maps::Scan>{};
  }();
  return scans;
}

uint64_t MemAvailableBytes() {
  std::ifstream in("/proc/meminfo");
  std::string key, unit;
  uint64_t kb = 0;
  while (in >> key >> kb >> unit) {
    if (key == "MemAvailable:") return kb * 1024;
  }
  return 0;
}

TEST(MapCli, RefusesAResolutionFarTooFine) {
  const auto start = std::chrono::steady_clock::now();
  const std::vector<maps::Scan>& scans = HallScans();
  ASSERT_EQ(scans.size(), kScans);
  // The occupancy_map stage's bound is 80% of MemAvailable; the estimate is
  // the library's, on the very scans and poses of the run (--no-optimize).
  maps::OccupancyOptions o;
  o.resolution = 1e-4;
  const uint64_t estimate = maps::OccupancyMap::EstimateBytes(scans, o);
  const uint64_t limit = MemAvailableBytes() / 10 * 8;
  std::printf("[ map ] estimate at 0.1 mm: %.1f GB, limit %.1f GB\n", estimate / 1e9, limit / 1e9);
  if (estimate < limit + limit / 5) {
    GTEST_SKIP() << "this machine has so much memory that the 0.1 mm map of the test hall ("
                 << estimate / 1e9 << " GB) might be allowed";
  }
  const std::string dir = FreshDir("fine");
  WriteScans(dir + "/scans", scans);
  std::vector<Rigid3> poses;
  for (const maps::Scan& s : scans) poses.push_back(s.world_from_sensor);
  WritePoses(dir + "/poses.txt", scans, poses);
  const std::string out = dir + "/out";
  const Result r = RunPercept({"map", "--scans", dir + "/scans", "--poses", dir + "/poses.txt",
                               "--no-optimize", "--out", out, "--resolution", "0.0001"});
  ExpectCleanFailure(r, out);
  EXPECT_NE(r.err.find("would need about"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out)) << "nothing should be written when the map is refused";
  // Refused before inserting anything: inserting some 3 x 10^9 voxel
  // updates would take far longer than this.
  EXPECT_LT(Seconds(start), 60);
  std::printf("[ map ] --resolution 0.0001: %.2f s\n", Seconds(start));
}

TEST(MapCli, DisconnectedGraphIsReported) {
  const auto start = std::chrono::steady_clock::now();
  const Dataset& d = Data();
  ASSERT_EQ(d.scans.size(), kScans);
  ASSERT_FALSE(d.closet.points.empty());
  const std::string dir = FreshDir("disconnected");
  // No pose file; scan 6 is replaced by a scan of an unrelated closet, so
  // the sequential matches 5 -> 6 and 6 -> 7 have nothing to agree on.
  std::vector<maps::Scan> scans = d.scans;
  scans[6].points = d.closet.points;
  WriteScans(dir + "/scans", scans);
  const std::string out = dir + "/out";
  const Result r = RunPercept({"map", "--scans", dir + "/scans", "--out", out, "--workspace",
                               dir + "/ws"});
  // What the code does: without odometry a failed sequential match cuts the
  // graph (scan_graph.h), each piece keeps its first scan fixed, and the run
  // succeeds with a warning in the summary.
  EXPECT_GE(r.exit_code, 0) << "did not run or exit normally";
  EXPECT_LT(r.exit_code, 128) << "crashed: " << r.err;
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("disconnected"), std::string::npos) << r.out;
  std::smatch m;
  // Both matches touching the closet scan fail. (Today 4 fail: the
  // constant-velocity seed is taken from a match with fitness >= min_fitness
  // even when its RMS rejected it, so the failure cascades to 7 -> 8 and
  // 8 -> 9; see the report. ">= 2" holds with and without that cascade.)
  ASSERT_TRUE(std::regex_search(r.out, m, std::regex(R"(\(([0-9]+) failed\))"))) << r.out;
  EXPECT_GE(std::stoi(m[1]), 2) << r.out;
  ASSERT_TRUE(std::regex_search(r.out, m, std::regex(R"(disconnected \(([0-9]+) pieces\))")))
      << r.out;
  EXPECT_GE(std::stoi(m[1]), 2) << r.out;
  // The first piece (scans 0..5, scan 0 fixed at the identity: no input
  // poses) is still right relative to scan 0.
  const std::vector<PoseLine> poses = ReadPoses(out + "/poses.txt");
  ASSERT_EQ(poses.size(), kScans);
  for (size_t k = 1; k < 6; ++k) {
    const Eigen::Vector3d expected = (d.truth[0].Inverse() * d.truth[k]).translation;
    const Eigen::Vector3d got(poses[k].v[0], poses[k].v[1], poses[k].v[2]);
    EXPECT_LT((got - expected).norm(), 0.05) << "scan " << k << ": " << got.transpose()
                                             << " expected " << expected.transpose();
  }
  EXPECT_TRUE(fs::is_regular_file(out + "/occupancy_map/map.bt"));
  std::printf("[ map ] disconnected graph: %.2f s\n%s", Seconds(start), r.out.c_str());
}

}  // namespace
}  // namespace percept
