// OctoMap files of ../shared/datasets/3d/mapping/octomap: geb079.bt reads
// with its 532,566 nodes and round-trips exactly; OctoMap's own spherical
// scan graph gives, through our insertion, the tree graph2tree builds (byte
// for byte), and Debian's octomap-tools read the files we write. Skipped,
// saying so, when the data or the tools are absent.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "percept/maps/occupancy_map.h"
#include "percept/maps/scans.h"
#include "test_util.h"

namespace percept::maps {
namespace {

const std::string kOctomap = std::string(PERCEPT_SHARED_DATASETS) + "/3d/mapping/octomap";

#define SKIP_WITHOUT(path)                                                    \
  if (!std::filesystem::exists(path)) {                                       \
    GTEST_SKIP() << "shared dataset not found: " << (path)                    \
                 << " (../shared/datasets is not available on this machine)"; \
  }
#define SKIP_WITHOUT_TOOL(tool)                                                          \
  if (std::system("command -v " tool " >/dev/null 2>&1") != 0) {                         \
    GTEST_SKIP() << tool " not found (Debian package octomap-tools; scripts/bootstrap)"; \
  }

// The tree data after the header's `data` line.
std::string TreeData(const std::string& bytes) {
  const size_t at = bytes.find("\ndata\n");
  return at == std::string::npos ? std::string() : bytes.substr(at + 6);
}

TEST(OctomapFiles, Geb079ReadsWithItsNodesAndRoundTrips) {
  const std::string path = kOctomap + "/geb079.bt";
  SKIP_WITHOUT(path);
  StatusOr<OccupancyMap> map = OccupancyMap::Read(path);
  ASSERT_TRUE(map.ok()) << map.status().ToString();
  const OccupancyStats s = map->Stats();
  // The header's `size`, and the leaf counts the dataset README gives from an
  // independent reader.
  EXPECT_EQ(s.nodes, 532566u);
  EXPECT_EQ(s.occupied_leaves, 143729u);
  EXPECT_EQ(s.free_leaves, 284415u);
  EXPECT_DOUBLE_EQ(s.resolution, 0.08);
  std::printf("geb079: %zu nodes, memory %llu bytes, full grid %llu bytes, %.1f x %.1f x %.1f m\n",
              s.nodes, static_cast<unsigned long long>(s.memory_bytes),
              static_cast<unsigned long long>(s.full_grid_bytes), s.max.x() - s.min.x(),
              s.max.y() - s.min.y(), s.max.z() - s.min.z());

  test::TempDir dir;
  ASSERT_TRUE(map->WriteBt(dir.Sub("g.bt")).ok());
  EXPECT_EQ(TreeData(test::Slurp(dir.Sub("g.bt"))), TreeData(test::Slurp(path)))
      << "the tree data differs from the source file";
  StatusOr<OccupancyMap> bt = OccupancyMap::Read(dir.Sub("g.bt"));
  ASSERT_TRUE(bt.ok());
  EXPECT_TRUE(bt->SameTree(*map, false));
  ASSERT_TRUE(map->WriteOt(dir.Sub("g.ot")).ok());
  StatusOr<OccupancyMap> ot = OccupancyMap::Read(dir.Sub("g.ot"));
  ASSERT_TRUE(ot.ok()) << ot.status().ToString();
  EXPECT_TRUE(ot->SameTree(*map, true, 0.0f));
  EXPECT_EQ(ot->Stats().nodes, 532566u);
}

TEST(OctomapFiles, SphericalScanGraphReads) {
  const std::string path = kOctomap + "/spherical_scan.graph";
  SKIP_WITHOUT(path);
  StatusOr<std::vector<Scan>> scans = ReadScanGraph(path);
  ASSERT_TRUE(scans.ok()) << scans.status().ToString();
  ASSERT_EQ(scans->size(), 1u);
  EXPECT_EQ((*scans)[0].points.size(), 10201u);
  EXPECT_NEAR(((*scans)[0].world_from_sensor.translation - Eigen::Vector3d(1, 0, -0.5)).norm(), 0,
              1e-6);
  EXPECT_NEAR((*scans)[0].world_from_sensor.rotation.angularDistance(Eigen::Quaterniond::Identity()),
              0, 1e-6);
}

// graph2tree on `graph` with `args`; returns false when it failed.
bool Graph2Tree(const std::string& graph, const std::string& out_bt, const std::string& args) {
  const std::string cmd = "graph2tree -i '" + graph + "' -o '" + out_bt + "' " + args +
                          " >'" + out_bt + ".log' 2>&1";
  return std::system(cmd.c_str()) == 0;
}

void ExpectSameAsGraph2Tree(const std::string& graph, double res, double max_range,
                            bool discretize) {
  SCOPED_TRACE(graph + " res " + std::to_string(res));
  test::TempDir dir;
  std::string args = "-res " + std::to_string(res);
  if (max_range > 0) args += " -m " + std::to_string(max_range);
  if (discretize) args += " -discretize";
  ASSERT_TRUE(Graph2Tree(graph, dir.Sub("ref.bt"), args)) << test::Slurp(dir.Sub("ref.bt.log"));

  StatusOr<std::vector<Scan>> scans = ReadScanGraph(graph);
  ASSERT_TRUE(scans.ok()) << scans.status().ToString();
  OccupancyOptions o;
  o.resolution = std::stod(std::to_string(res));  // what graph2tree parsed
  o.max_range = max_range > 0 ? std::stod(std::to_string(max_range)) : -1;
  o.discretize = discretize;
  OccupancyMap map(o);
  ASSERT_TRUE(map.Insert(*scans).ok());
  ASSERT_TRUE(map.WriteOt(dir.Sub("ours.ot")).ok());
  ASSERT_TRUE(map.WriteBt(dir.Sub("ours.bt")).ok());
  // graph2tree writes the full tree as <out>.ot before converting it.
  EXPECT_EQ(test::Slurp(dir.Sub("ours.ot")), test::Slurp(dir.Sub("ref.bt.ot")));
  EXPECT_EQ(test::Slurp(dir.Sub("ours.bt")), test::Slurp(dir.Sub("ref.bt")));
  StatusOr<OccupancyMap> ref = OccupancyMap::Read(dir.Sub("ref.bt"));
  ASSERT_TRUE(ref.ok());
  EXPECT_EQ(ref->Stats().nodes, map.Stats().nodes);
}

TEST(OctomapFiles, SameTreeAsGraph2TreeOnOctomapsSphericalScan) {
  const std::string path = kOctomap + "/spherical_scan.graph";
  SKIP_WITHOUT(path);
  SKIP_WITHOUT_TOOL("graph2tree");
  ExpectSameAsGraph2Tree(path, 0.1, -1, false);
  ExpectSameAsGraph2Tree(path, 0.02, -1, false);
  ExpectSameAsGraph2Tree(path, 0.05, 3.0, false);
  ExpectSameAsGraph2Tree(path, 0.05, -1, true);
}

TEST(OctomapFiles, OctomapToolsReadOurFiles) {
  const std::string path = kOctomap + "/spherical_scan.graph";
  SKIP_WITHOUT(path);
  SKIP_WITHOUT_TOOL("convert_octree");
  StatusOr<std::vector<Scan>> scans = ReadScanGraph(path);
  ASSERT_TRUE(scans.ok());
  OccupancyMap map;
  ASSERT_TRUE(map.Insert(*scans).ok());
  test::TempDir dir;
  ASSERT_TRUE(map.WriteOt(dir.Sub("ours.ot")).ok());
  ASSERT_TRUE(map.WriteBt(dir.Sub("ours.bt")).ok());
  // convert_octree reads .bt and writes .ot (and back): OctoMap's own reader
  // on our bytes, and our reader on its output.
  const std::string cmd = "convert_octree '" + dir.Sub("ours.bt") + "' '" + dir.Sub("conv.ot") +
                          "' >/dev/null 2>&1 && convert_octree '" + dir.Sub("ours.ot") + "' '" +
                          dir.Sub("conv.bt") + "' >/dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  StatusOr<OccupancyMap> from_bt = OccupancyMap::Read(dir.Sub("conv.ot"));
  ASSERT_TRUE(from_bt.ok()) << from_bt.status().ToString();
  EXPECT_TRUE(from_bt->SameTree(map, false));
  StatusOr<OccupancyMap> from_ot = OccupancyMap::Read(dir.Sub("conv.bt"));
  ASSERT_TRUE(from_ot.ok()) << from_ot.status().ToString();
  EXPECT_EQ(from_ot->Stats().nodes, map.Stats().nodes);
}

}  // namespace
}  // namespace percept::maps
