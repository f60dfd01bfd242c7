// Occupancy maps on synthetic scans: the tree equals OctoMap's own
// insertPointCloud (byte for byte, as .ot and .bt), files round-trip, queries
// answer, and an oversized run is refused before it starts.
#include <gtest/gtest.h>

#include <octomap/OcTree.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "percept/maps/occupancy_map.h"
#include "percept/maps/scans.h"
#include "test_util.h"

namespace percept::maps {
namespace {

// The room's walls lie inside voxels (not on their faces) at the resolutions
// used here, so that a query at a wall point is not decided by rounding.
const Eigen::Vector3d kLo(-3.013, -2.021, 0.017), kHi(2.987, 1.979, 3.011);

// A scan of a 6 x 4 x 3 m box room from `origin` (sensor frame = yaw `yaw`
// about z), rays on a spherical grid, exact wall hits plus noise.
Scan RoomScan(const Eigen::Vector3d& origin, double yaw, int az_steps, int el_steps, double noise,
              uint64_t seed) {
  Scan scan;
  scan.name = "scan";
  scan.has_pose = true;
  scan.world_from_sensor =
      Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())), origin);
  const Eigen::Vector3d& lo = kLo;
  const Eigen::Vector3d& hi = kHi;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, noise);
  std::vector<Eigen::Vector3d> pts;
  for (int a = 0; a < az_steps; ++a) {
    for (int e = 0; e < el_steps; ++e) {
      const double az = 2 * M_PI * a / az_steps;
      const double el = -1.2 + 2.4 * e / (el_steps - 1);
      const Eigen::Vector3d d_world(std::cos(el) * std::cos(az + yaw),
                                    std::cos(el) * std::sin(az + yaw), std::sin(el));
      double t = INFINITY;
      for (int k = 0; k < 3; ++k) {
        if (d_world[k] > 1e-9) t = std::min(t, (hi[k] - origin[k]) / d_world[k]);
        if (d_world[k] < -1e-9) t = std::min(t, (lo[k] - origin[k]) / d_world[k]);
      }
      const Eigen::Vector3d d_sensor(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                                     std::sin(el));
      pts.push_back(d_sensor * (t + n(rng)));
    }
  }
  scan.points.Resize(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) scan.points.positions.col(static_cast<Eigen::Index>(i)) = pts[i];
  return scan;
}

std::vector<Scan> RoomScans() {
  return {RoomScan({0.3, 0.2, 1.2}, 0.0, 120, 40, 0.02, 1),
          RoomScan({-1.5, -0.4, 1.0}, 0.7, 120, 40, 0.02, 2),
          RoomScan({1.7, 0.9, 1.5}, -2.1, 120, 40, 0.02, 3)};
}

// OctoMap's own insertion, as graph2tree does it.
std::string ReferenceTree(const std::vector<Scan>& scans, const OccupancyOptions& o, bool binary) {
  octomap::OcTree tree(o.resolution);
  tree.setProbHit(o.prob_hit);
  tree.setProbMiss(o.prob_miss);
  tree.setClampingThresMin(o.clamping_min);
  tree.setClampingThresMax(o.clamping_max);
  for (const Scan& s : scans) {
    octomap::Pointcloud pc;
    for (Eigen::Index i = 0; i < s.points.positions.cols(); ++i) {
      pc.push_back(static_cast<float>(s.points.positions(0, i)),
                   static_cast<float>(s.points.positions(1, i)),
                   static_cast<float>(s.points.positions(2, i)));
    }
    const Eigen::Quaterniond& q = s.world_from_sensor.rotation;
    const Eigen::Vector3d& t = s.world_from_sensor.translation;
    octomap::pose6d frame(octomap::point3d(t.x(), t.y(), t.z()),
                          octomath::Quaternion(q.w(), q.x(), q.y(), q.z()));
    const octomap::point3d sensor = frame.inv().transform(frame.trans());
    pc.transform(frame);
    tree.insertPointCloud(pc, frame.transform(sensor), o.max_range, false, o.discretize);
  }
  std::ostringstream out;
  if (binary) {
    tree.toMaxLikelihood();
    tree.prune();
    tree.writeBinaryConst(out);
  } else {
    tree.write(out);
  }
  return out.str();
}

struct Variant {
  double resolution;
  double max_range;
  bool discretize;
  int threads;
};

class OccupancyEquivalence : public ::testing::TestWithParam<Variant> {};

TEST_P(OccupancyEquivalence, TreeEqualsOctomapInsertPointCloud) {
  const Variant v = GetParam();
  OccupancyOptions o;
  o.resolution = v.resolution;
  o.max_range = v.max_range;
  o.discretize = v.discretize;
  o.threads = v.threads;
  const std::vector<Scan> scans = RoomScans();
  OccupancyMap map(o);
  StatusOr<InsertStats> stats = map.Insert(scans);
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  EXPECT_EQ(stats->scans, 3u);
  EXPECT_EQ(stats->points, 3u * 120 * 40);
  EXPECT_GT(stats->occupied_updates, 0u);

  test::TempDir dir;
  ASSERT_TRUE(map.WriteOt(dir.Sub("m.ot")).ok());
  EXPECT_EQ(test::Slurp(dir.Sub("m.ot")), ReferenceTree(scans, o, false)) << "the .ot differs";
  ASSERT_TRUE(map.WriteBt(dir.Sub("m.bt")).ok());
  EXPECT_EQ(test::Slurp(dir.Sub("m.bt")), ReferenceTree(scans, o, true)) << "the .bt differs";
}

INSTANTIATE_TEST_SUITE_P(Settings, OccupancyEquivalence,
                         ::testing::Values(Variant{0.1, -1, false, 2}, Variant{0.05, -1, false, 1},
                                           Variant{0.1, 2.5, false, 2}, Variant{0.1, -1, true, 2},
                                           Variant{0.2, 3.0, true, 3}));

TEST(OccupancyMap, FilesRoundTripExactly) {
  OccupancyMap map;
  ASSERT_TRUE(map.Insert(RoomScans()).ok());
  test::TempDir dir;
  ASSERT_TRUE(map.WriteOt(dir.Sub("a.ot")).ok());
  StatusOr<OccupancyMap> ot = OccupancyMap::Read(dir.Sub("a.ot"));
  ASSERT_TRUE(ot.ok()) << ot.status().ToString();
  EXPECT_TRUE(ot->SameTree(map, true, 0.0f));
  ASSERT_TRUE(ot->WriteOt(dir.Sub("b.ot")).ok());
  EXPECT_EQ(test::Slurp(dir.Sub("a.ot")), test::Slurp(dir.Sub("b.ot")));

  ASSERT_TRUE(map.WriteBt(dir.Sub("a.bt")).ok());
  StatusOr<OccupancyMap> bt = OccupancyMap::Read(dir.Sub("a.bt"));
  ASSERT_TRUE(bt.ok()) << bt.status().ToString();
  EXPECT_TRUE(bt->SameTree(map, false));
  EXPECT_EQ(bt->Stats().nodes, map.Stats().nodes);
  ASSERT_TRUE(bt->WriteBt(dir.Sub("b.bt")).ok());
  EXPECT_EQ(test::Slurp(dir.Sub("a.bt")), test::Slurp(dir.Sub("b.bt")));
}

TEST(OccupancyMap, QueriesSeeTheRoom) {
  OccupancyOptions o;
  o.resolution = 0.05;
  OccupancyMap map(o);
  // One dense, noise-free scan: every end voxel is occupied after it.
  const Scan scan = RoomScan({0.2, 0.1, 1.4}, 0.3, 720, 240, 0.0, 4);
  ASSERT_TRUE(map.Insert({scan}).ok());
  const PointSet world = WorldPoints(scan);
  for (Eigen::Index i = 0; i < world.positions.cols(); i += 97) {
    ASSERT_EQ(map.At(world.positions.col(i)), Occupancy::kOccupied) << world.positions.col(i).transpose();
    ASSERT_GT(map.Probability(world.positions.col(i)), 0.5);
  }
  // Inside: free. Outside the walls: unknown.
  EXPECT_EQ(map.At({0.0, 0.0, 1.5}), Occupancy::kFree);
  EXPECT_EQ(map.At({4.0, 0.0, 1.5}), Occupancy::kUnknown);
  EXPECT_LT(map.Probability({4.0, 0.0, 1.5}), 0);
  Eigen::Vector3d hit;
  ASSERT_TRUE(map.CastRay({0, 0, 1.5}, {1, 0, 0}, -1, true, &hit));
  EXPECT_NEAR(hit.x(), kHi.x(), 0.05) << "the x = 3 wall, within a leaf";
  EXPECT_FALSE(map.CastRay({0, 0, 1.5}, {1, 0, 0}, 2.0, true, &hit)) << "the wall is 3 m away";
  const OccupancyStats s = map.Stats();
  EXPECT_EQ(map.OccupiedVoxels().size(), s.occupied_leaves);
  EXPECT_EQ(map.FreeVoxels().size(), s.free_leaves);
  EXPECT_EQ(s.leaves, s.occupied_leaves + s.free_leaves);
  EXPECT_GT(s.full_grid_bytes, s.memory_bytes);
  for (const Voxel& v : map.OccupiedVoxels()) {
    // Every occupied voxel is near a wall of the 6 x 4 x 3 box.
    const Eigen::Vector3d& c = v.center;
    const Eigen::Vector3d to_lo = (c - kLo).cwiseAbs(), to_hi = (c - kHi).cwiseAbs();
    const double d = std::min(to_lo.minCoeff(), to_hi.minCoeff());
    ASSERT_LT(d, v.size + 0.1) << c.transpose();
  }
  test::TempDir dir;
  EXPECT_TRUE(map.WriteOccupiedPly(dir.Sub("occ.ply")).ok());
  EXPECT_TRUE(map.WriteTopViewPng(dir.Sub("top.png")).ok());
  EXPECT_EQ(test::Slurp(dir.Sub("top.png")).substr(1, 3), "PNG");
}

TEST(OccupancyMap, RefusesARunTooLargeForMemoryBeforeInserting) {
  OccupancyOptions o;
  o.resolution = 0.001;
  o.max_memory_bytes = 1 << 20;
  OccupancyMap map(o);
  StatusOr<InsertStats> stats = map.Insert(RoomScans());
  ASSERT_FALSE(stats.ok());
  EXPECT_EQ(stats.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(stats.status().message().find("would need about"), std::string::npos)
      << stats.status().message();
  EXPECT_EQ(map.Stats().nodes, 0u) << "nothing may be inserted";
  EXPECT_GT(OccupancyMap::EstimateBytes(RoomScans(), o), uint64_t{1} << 20);
}

TEST(OccupancyMap, ReadRefusesOtherFilesWithTheirName) {
  test::TempDir dir;
  test::Spit(dir.Sub("x.bt"), "hello\n");
  StatusOr<OccupancyMap> m = OccupancyMap::Read(dir.Sub("x.bt"));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("x.bt: byte 0"), std::string::npos) << m.status().message();
  EXPECT_FALSE(OccupancyMap::Read(dir.Sub("missing.bt")).ok());
}

TEST(OccupancyMap, ScansWithoutPoseAndBadOptionsAreRefused) {
  std::vector<Scan> scans = RoomScans();
  scans[1].has_pose = false;
  OccupancyMap map;
  EXPECT_FALSE(map.Insert(scans).ok());
  OccupancyOptions o;
  o.prob_hit = 0.3;
  EXPECT_FALSE(o.Check().ok());
}

// The byte offset N of a "PATH: byte N: ..." message; npos when absent.
size_t ByteOffset(const std::string& path, const std::string& message) {
  const std::string prefix = path + ": byte ";
  if (message.rfind(prefix, 0) != 0) return std::string::npos;
  return std::stoul(message.substr(prefix.size()));
}

// Read checks the header and the node records before OctoMap parses them: a
// damaged file is a ParseError "PATH: byte N: ...", never a crash.
TEST(OccupancyMap, ReadRefusesDamagedFilesWithNameAndByteOffset) {
  test::TempDir dir;
  EXPECT_EQ(OccupancyMap::Read(dir.Sub("missing.bt")).status().code(), StatusCode::kNotFound);

  octomap::OcTree tree(0.1);
  for (double x = 0.05; x < 2.0; x += 0.1) tree.updateNode(octomap::point3d(x, 0.05, 0.05), true);
  const std::string good = dir.Sub("good.bt");
  ASSERT_TRUE(tree.writeBinary(good));
  const std::string bytes = test::Slurp(good);
  const size_t data = bytes.find("data\n") + 5;
  const std::string good_ot = dir.Sub("good.ot");
  ASSERT_TRUE(tree.write(good_ot));
  const std::string ot_bytes = test::Slurp(good_ot);
  const size_t ot_data = ot_bytes.find("data\n") + 5;
  std::string nan_ot = ot_bytes;  // the root's log-odds
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(&nan_ot[ot_data], &nan, sizeof(nan));

  constexpr size_t kAny = std::string::npos;
  struct Case {
    std::string name, content, expect;
    size_t offset_min, offset_max;  // the byte offset in the message; kAny: any
  };
  const std::string bt_head = "# Octomap OcTree binary file\nid OcTree\n";  // 39 bytes
  const std::string all_inner(4000, '\xff');  // every child "has children": too deep
  const std::vector<Case> cases = {
      {"empty.bt", "", "empty", 0, 0},
      {"garbage.bt", "hello world\n", "expected '# Octomap", 0, 0},
      {"noheader.bt", bt_head, "header ends", 39, 39},
      {"nores.bt", bt_head + "size 1\ndata\n", "no 'res'", 51, 51},
      {"badres.bt", bt_head + "res -1\ndata\n", "expected 'res", 39, 39},
      {"badkey.bt", bt_head + "colour 1\nres 0.1\ndata\n", "unknown header key", 39, 39},
      {"truncated.bt", bytes.substr(0, data + 10), "truncated", data, data + 10},
      // The record at depth 15 (the 16th) claims children.
      {"deep.bt", bytes.substr(0, data) + all_inner, "depth", data + 30, data + 30},
      {"wrongsize.bt", bt_head + "size 5\nres 0.1\ndata\n" + std::string(2, '\0'), "size 5", 39,
       39},
      {"color.ot", "# Octomap OcTree file\nid ColorOcTree\nsize 1\nres 0.1\ndata\n", "ColorOcTree",
       22, 22},
      {"truncated.ot", ot_bytes.substr(0, ot_bytes.size() - 3), "truncated", ot_data, kAny},
      {"nan.ot", nan_ot, "non-finite", ot_data, ot_data},
  };
  for (const Case& c : cases) {
    const std::string path = dir.Sub(c.name);
    test::Spit(path, c.content);
    auto map = OccupancyMap::Read(path);
    ASSERT_FALSE(map.ok()) << c.name;
    const std::string& message = map.status().message();
    EXPECT_EQ(map.status().code(), StatusCode::kParseError) << message;
    EXPECT_NE(message.find(path), std::string::npos) << message;
    EXPECT_NE(message.find(c.expect), std::string::npos) << c.name << ": " << message;
    const size_t offset = ByteOffset(path, message);
    ASSERT_NE(offset, std::string::npos) << "no 'PATH: byte N: ' in: " << message;
    EXPECT_GE(offset, c.offset_min) << message;
    if (c.offset_max != kAny) {
      EXPECT_LE(offset, c.offset_max) << message;
    }
  }
  // The undamaged files read, with OctoMap's tree.
  for (const std::string& path : {good, good_ot}) {
    auto map = OccupancyMap::Read(path);
    ASSERT_TRUE(map.ok()) << map.status().ToString();
    EXPECT_EQ(map->Stats().nodes, tree.size()) << path;
    EXPECT_EQ(map->Stats().occupied_leaves, 20u) << path;
  }
}

TEST(OccupancyMap, EmptyMapsRoundTrip) {
  test::TempDir dir;
  OccupancyMap map;
  ASSERT_TRUE(map.WriteBt(dir.Sub("e.bt")).ok());
  ASSERT_TRUE(map.WriteOt(dir.Sub("e.ot")).ok());
  for (const std::string& path : {dir.Sub("e.bt"), dir.Sub("e.ot")}) {
    StatusOr<OccupancyMap> read = OccupancyMap::Read(path);
    ASSERT_TRUE(read.ok()) << read.status().ToString();
    EXPECT_EQ(read->Stats().nodes, 0u);
    EXPECT_TRUE(read->Bounds().isEmpty());
    EXPECT_TRUE(read->SameTree(map, true));
  }
}

// Create + SetBox / SetVoxel, and the queries on the result, with exact
// answers: a free 1 m cube [0, 1]^3 of 0.1 m voxels, one occupied voxel.
TEST(OccupancyMap, CreateAndSetBoxBuildSyntheticMaps) {
  EXPECT_EQ(OccupancyMap::Create(0.0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(OccupancyMap::Create(-0.1).ok());
  EXPECT_FALSE(OccupancyMap::Create(std::nan("")).ok());
  StatusOr<OccupancyMap> created = OccupancyMap::Create(0.1);
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  OccupancyMap& map = *created;
  EXPECT_DOUBLE_EQ(map.resolution(), 0.1);
  EXPECT_TRUE(map.Bounds().isEmpty());
  EXPECT_FALSE(map.IsFree({0.05, 0.05, 0.05})) << "outside the (empty) bounds";
  EXPECT_TRUE(std::isinf(map.DistanceToOccupied({0.0, 0.0, 0.0}, 1.0)));

  map.SetBox({0.05, 0.05, 0.05}, {0.95, 0.95, 0.95}, Occupancy::kFree);
  OccupancyStats s = map.Stats();
  EXPECT_EQ(s.free_leaves, 1000u);
  EXPECT_EQ(s.occupied_leaves, 0u);
  Eigen::AlignedBox3d b = map.Bounds();
  EXPECT_LT(b.min().norm(), 1e-6);
  EXPECT_LT((b.max() - Eigen::Vector3d::Ones()).norm(), 1e-6);

  map.SetVoxel({0.52, 0.47, 0.33}, Occupancy::kOccupied);  // centre (0.55, 0.45, 0.35)
  s = map.Stats();
  EXPECT_EQ(s.free_leaves, 999u);
  EXPECT_EQ(s.occupied_leaves, 1u);
  EXPECT_EQ(map.At({0.55, 0.45, 0.35}), Occupancy::kOccupied);
  EXPECT_GT(map.Probability({0.55, 0.45, 0.35}), 0.9);
  EXPECT_FALSE(map.IsFree({0.55, 0.45, 0.35}));
  EXPECT_TRUE(map.IsFree({0.15, 0.45, 0.35}));
  EXPECT_FALSE(map.IsFree({1.5, 0.45, 0.35})) << "outside the bounds";
  EXPECT_FALSE(map.IsFree({std::nan(""), 0.45, 0.35}));
  EXPECT_EQ(map.At({std::nan(""), 0.0, 0.0}), Occupancy::kUnknown);
  EXPECT_EQ(map.At({1e9, 0.0, 0.0}), Occupancy::kUnknown) << "outside the key range";
  EXPECT_NEAR(map.DistanceToOccupied({0.15, 0.45, 0.35}, 1.0), 0.4, 1e-9);
  EXPECT_NEAR(map.DistanceToOccupied({0.55, 0.45, 0.35}, 1e-6), 0.0, 1e-9);
  EXPECT_TRUE(std::isinf(map.DistanceToOccupied({0.15, 0.45, 0.35}, 0.3)));
  EXPECT_TRUE(std::isinf(map.DistanceToOccupied({0.15, 0.45, 0.35}, -1.0)));

  // Unknown inside the bounds: free only when unknown counts as free.
  map.SetVoxel({0.95, 0.95, 0.95}, Occupancy::kUnknown);
  EXPECT_EQ(map.At({0.95, 0.95, 0.95}), Occupancy::kUnknown);
  EXPECT_EQ(map.Stats().free_leaves, 998u);
  EXPECT_TRUE(map.IsFree({0.95, 0.95, 0.95}));
  EXPECT_FALSE(map.IsFree({0.95, 0.95, 0.95}, /*unknown_is_free=*/false));

  // The bounds follow a change; a box with a corner outside the key range
  // sets nothing.
  map.SetBox({1.05, 0.05, 0.05}, {1.05, 0.05, 0.05}, Occupancy::kOccupied);
  EXPECT_NEAR(map.Bounds().max().x(), 1.1, 1e-6);
  const size_t nodes = map.Stats().nodes;
  map.SetBox({0.05, 0.05, 0.05}, {1e9, 0.05, 0.05}, Occupancy::kOccupied);
  EXPECT_EQ(map.Stats().nodes, nodes);
  EXPECT_EQ(map.Stats().occupied_leaves, 2u);

  // Files: what the builders made reads back as the same tree.
  test::TempDir dir;
  ASSERT_TRUE(map.WriteOt(dir.Sub("s.ot")).ok());
  StatusOr<OccupancyMap> ot = OccupancyMap::Read(dir.Sub("s.ot"));
  ASSERT_TRUE(ot.ok()) << ot.status().ToString();
  EXPECT_TRUE(ot->SameTree(map, true, 0.0f));
  ASSERT_TRUE(map.WriteBt(dir.Sub("s.bt")).ok());
  StatusOr<OccupancyMap> bt = OccupancyMap::Read(dir.Sub("s.bt"));
  ASSERT_TRUE(bt.ok()) << bt.status().ToString();
  EXPECT_TRUE(bt->SameTree(map, false));
  EXPECT_TRUE(bt->Bounds().isApprox(map.Bounds()));
}

}  // namespace
}  // namespace percept::maps
