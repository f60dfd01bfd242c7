// Scan inputs: pose files (and their errors), folders of scans, OctoMap
// .graph files written and read back.
#include <gtest/gtest.h>

#include <filesystem>

#include "percept/cloud/io.h"
#include "percept/maps/scans.h"
#include "test_util.h"

namespace percept::maps {
namespace {

std::string Error(const StatusOr<std::vector<PoseEntry>>& r) {
  return r.ok() ? std::string("(ok)") : r.status().message();
}

TEST(PoseFile, RoundTripsExactly) {
  std::vector<PoseEntry> poses = {
      {"a", Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized())),
                   Eigen::Vector3d(1.0 / 3, -2.5, 1e-7))},
      {"b", Rigid3()}};
  test::TempDir dir;
  ASSERT_TRUE(WritePoseFile(dir.Sub("p.txt"), poses, "two poses").ok());
  StatusOr<std::vector<PoseEntry>> back = ReadPoseFile(dir.Sub("p.txt"));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->size(), 2u);
  EXPECT_EQ((*back)[0].name, "a");
  EXPECT_EQ((*back)[0].world_from_sensor.translation, poses[0].world_from_sensor.translation);
  EXPECT_NEAR((*back)[0].world_from_sensor.rotation.angularDistance(poses[0].world_from_sensor.rotation),
              0, 1e-15);
}

TEST(PoseFile, ErrorsNameFileLineAndColumn) {
  test::TempDir dir;
  const std::string p = dir.Sub("p.txt");
  test::Spit(p, "# c\na 0 0 0 0 0 0 1\nb 0 0 0 0 0 1\n");
  EXPECT_NE(Error(ReadPoseFile(p)).find("p.txt:3:1: expected 8 fields"), std::string::npos)
      << Error(ReadPoseFile(p));
  test::Spit(p, "a 0 nan 0 0 0 0 1\n");
  EXPECT_NE(Error(ReadPoseFile(p)).find("p.txt:1:5: expected a finite number"), std::string::npos)
      << Error(ReadPoseFile(p));
  test::Spit(p, "a 0 0 0 0 0 0 2\n");
  EXPECT_NE(Error(ReadPoseFile(p)).find("norm 2"), std::string::npos) << Error(ReadPoseFile(p));
  test::Spit(p, "a 0 0 0 0 0 0 1\na.ply 1 0 0 0 0 0 1\n");
  EXPECT_NE(Error(ReadPoseFile(p)).find("p.txt:2:1"), std::string::npos) << Error(ReadPoseFile(p));
  test::Spit(p, "# nothing\n");
  EXPECT_FALSE(ReadPoseFile(p).ok());
}

PointSet Points(int n, double scale) {
  PointSet p;
  p.Resize(n);
  for (int i = 0; i < n; ++i) p.positions.col(i) = Eigen::Vector3d(i * scale, 1, -i * 0.5 * scale);
  return p;
}

TEST(ScanFolder, ReadsScansWithPosesAndChecksTheirCount) {
  test::TempDir dir;
  const std::string scans = dir.Sub("scans");
  std::filesystem::create_directories(scans);
  ASSERT_TRUE(cloud::WriteCloud(scans + "/s1.ply", Points(10, 1)).ok());
  ASSERT_TRUE(cloud::WriteCloud(scans + "/s0.xyz", Points(5, 1)).ok());
  test::Spit(dir.Sub("poses.txt"), "s0 1 2 3 0 0 0 1\ns1.ply 4 5 6 0 0 0.7071067811865476 0.7071067811865476\n");
  ReadScansOptions o;
  o.pose_file = dir.Sub("poses.txt");
  StatusOr<std::vector<Scan>> r = ReadScanFolder(scans, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->size(), 2u);
  EXPECT_EQ((*r)[0].name, "s0");
  EXPECT_EQ((*r)[0].points.size(), 5u);
  EXPECT_TRUE((*r)[1].has_pose);
  EXPECT_EQ((*r)[1].world_from_sensor.translation, Eigen::Vector3d(4, 5, 6));
  // World points: rotated 90 degrees about z, then moved.
  const PointSet w = WorldPoints((*r)[1]);
  EXPECT_NEAR((w.positions.col(2) - Eigen::Vector3d(4 - 1, 5 + 2, 6 - 1)).norm(), 0, 1e-12);

  test::Spit(dir.Sub("poses.txt"), "s0 1 2 3 0 0 0 1\n");
  r = ReadScanFolder(scans, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("none for 's1'"), std::string::npos) << r.status().message();
  test::Spit(dir.Sub("poses.txt"), "s0 1 2 3 0 0 0 1\ns1 1 2 3 0 0 0 1\ns2 1 2 3 0 0 0 1\n");
  r = ReadScanFolder(scans, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("'s2'"), std::string::npos) << r.status().message();

  std::filesystem::create_directories(dir.Sub("empty"));
  EXPECT_FALSE(ReadScanFolder(dir.Sub("empty")).ok());
}

TEST(ScanGraphFile, RoundTripsThroughOctomap) {
  std::vector<Scan> scans(3);
  for (int i = 0; i < 3; ++i) {
    scans[i].name = "x";
    scans[i].points = Points(7 + i, 0.25);
    scans[i].has_pose = true;
    scans[i].world_from_sensor = Rigid3(
        Eigen::Quaterniond(Eigen::AngleAxisd(0.5 * i, Eigen::Vector3d::UnitZ())),
        Eigen::Vector3d(i, 0.5, -0.25));
  }
  test::TempDir dir;
  ASSERT_TRUE(WriteScanGraph(dir.Sub("g.graph"), scans).ok());
  StatusOr<std::vector<Scan>> back = ReadScanGraph(dir.Sub("g.graph"));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->size(), 3u);
  EXPECT_EQ((*back)[2].name, "scan_0002");
  EXPECT_EQ((*back)[2].points.size(), 9u);
  for (int i = 0; i < 3; ++i) {
    // Single precision inside OctoMap.
    EXPECT_NEAR(((*back)[i].points.positions - scans[i].points.positions).norm(), 0, 1e-5);
    EXPECT_NEAR(((*back)[i].world_from_sensor.translation - scans[i].world_from_sensor.translation).norm(),
                0, 1e-6);
    EXPECT_NEAR((*back)[i].world_from_sensor.rotation.angularDistance(scans[i].world_from_sensor.rotation),
                0, 1e-6);
  }
  // Truncated: refused with a byte offset, never read by OctoMap.
  const std::string bytes = test::Slurp(dir.Sub("g.graph"));
  test::Spit(dir.Sub("t.graph"), bytes.substr(0, bytes.size() - 20));
  StatusOr<std::vector<Scan>> t = ReadScanGraph(dir.Sub("t.graph"));
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("t.graph: byte "), std::string::npos) << t.status().message();
  test::Spit(dir.Sub("z.graph"), std::string("\xff\xff\xff\x7f", 4));
  EXPECT_FALSE(ReadScanGraph(dir.Sub("z.graph")).ok());
}

}  // namespace
}  // namespace percept::maps
