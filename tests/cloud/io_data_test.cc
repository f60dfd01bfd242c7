// Point-cloud and mesh readers on the shared 3D datasets
// (../shared/datasets/3d). Expected counts come from the dataset READMEs.
// Each test skips, saying so, when its file is absent.
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "percept/cloud/io.h"
#include "test_util.h"

namespace percept::cloud {
namespace {

std::string Data3d(const std::string& rel) {
  return std::string(PERCEPT_SHARED_DATASETS) + "/3d/" + rel;
}

#define SKIP_IF_ABSENT(path)                                                     \
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "shared dataset file absent: " << (path)

std::map<int, size_t> LabelCounts(const PointSet& ps) {
  std::map<int, size_t> counts;
  for (Eigen::Index i = 0; i < ps.labels.size(); ++i) ++counts[ps.labels(i)];
  return counts;
}

TEST(PlyIoDataTest, BunnyScansHaveTheirVertexCounts) {
  const std::pair<const char*, size_t> scans[] = {
      {"bun000.ply", 40256}, {"bun045.ply", 40097}, {"bun090.ply", 30379}, {"bun180.ply", 40251},
      {"bun270.ply", 31701}, {"bun315.ply", 35336}, {"chin.ply", 37738},   {"ear_back.ply", 32193},
      {"top2.ply", 38298},   {"top3.ply", 36023}};
  for (const auto& [name, count] : scans) {
    const std::string path = Data3d(std::string("bunny/") + name);
    SKIP_IF_ABSENT(path);
    CloudFileInfo info;
    auto r = ReadCloud(path, {}, &info);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(r->size(), count) << name;
    EXPECT_EQ(info.points_in_file, count) << name;
    EXPECT_EQ(info.non_finite_dropped, 0u) << name;
    EXPECT_EQ(info.format, "ply binary_little_endian");
    EXPECT_EQ(info.fields, (std::vector<std::string>{"x", "y", "z"})) << name;
    EXPECT_EQ(r->origin, Eigen::Vector3d::Zero());
    EXPECT_FALSE(r->HasNormals() || r->HasColors() || r->HasIntensities() || r->HasLabels());
    // The bunny is about 0.15 m across (README), in metres.
    const Eigen::Vector3d extent =
        r->positions.rowwise().maxCoeff() - r->positions.rowwise().minCoeff();
    EXPECT_GT(extent.maxCoeff(), 0.08) << name;
    EXPECT_LT(extent.maxCoeff(), 0.25) << name;
  }
}

TEST(PlyIoDataTest, Bun000FirstVertexIsStoredAsFloat32) {
  const std::string path = Data3d("bunny/bun000.ply");
  SKIP_IF_ABSENT(path);
  const std::string bytes = test::Slurp(path);
  const size_t body = bytes.find("end_header\n");
  ASSERT_NE(body, std::string::npos);
  float first[3];
  std::memcpy(first, bytes.data() + body + 11, sizeof(first));
  auto r = ReadCloud(path);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  for (int d = 0; d < 3; ++d) EXPECT_EQ(r->positions(d, 0), static_cast<double>(first[d]));
}

TEST(PlyIoDataTest, ZipperedMeshVerticesAndAsciiOriginal) {
  const std::string path = Data3d("bunny/bun_zipper.ply");
  SKIP_IF_ABSENT(path);
  CloudFileInfo info;
  auto r = ReadCloud(path, {}, &info);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->size(), 35947u);
  EXPECT_EQ(info.fields, (std::vector<std::string>{"x", "y", "z", "confidence", "intensity"}));
  ASSERT_TRUE(r->HasIntensities());
  EXPECT_GE(r->intensities.minCoeff(), 0.0f);
  EXPECT_LE(r->intensities.maxCoeff(), 1.0f);

  const std::string ascii = Data3d("bunny/bun_zipper_res4.ply");
  SKIP_IF_ABSENT(ascii);
  CloudFileInfo ainfo;
  auto a = ReadCloud(ascii, {}, &ainfo);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(ainfo.format, "ply ascii");
  ASSERT_EQ(a->size(), 453u);
  // First vertex line of the original: -0.0312216 0.126304 0.00514924 0.850855 0.5
  EXPECT_NEAR(a->positions(0, 0), -0.0312216, 1e-12);
  EXPECT_NEAR(a->positions(1, 0), 0.126304, 1e-12);
  EXPECT_FLOAT_EQ(a->intensities(0), 0.5f);
}

TEST(MeshIoDataTest, ZipperedBunnyMesh) {
  const std::string path = Data3d("bunny/bun_zipper.ply");
  SKIP_IF_ABSENT(path);
  auto mesh = ReadMesh(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  EXPECT_EQ(mesh->triangles.cols(), 69451);
  EXPECT_LE(mesh->vertices.cols(), 35947);
  EXPECT_GT(mesh->vertices.cols(), 30000);
  // A 0.15 m bunny: surface area of a few hundred cm².
  EXPECT_GT(mesh->Area(), 0.02);
  EXPECT_LT(mesh->Area(), 0.1);
  const PointSet ps = SampleMesh(*mesh, 5000, 3);
  ASSERT_EQ(ps.size(), 5000u);
  const Eigen::Vector3d lo = mesh->vertices.rowwise().minCoeff();
  const Eigen::Vector3d hi = mesh->vertices.rowwise().maxCoeff();
  for (size_t i = 0; i < ps.size(); ++i) {
    const Eigen::Vector3d p = ps.World(i);
    ASSERT_TRUE((p.array() >= lo.array() - 1e-9).all() && (p.array() <= hi.array() + 1e-9).all());
  }
}

TEST(PcdIoDataTest, RedkitchenPairBinaryFloat32) {
  for (const auto& [name, count] : {std::pair<const char*, size_t>{"src.pcd", 15953},
                                    std::pair<const char*, size_t>{"ref.pcd", 18977}}) {
    const std::string path = Data3d(std::string("3dmatch-redkitchen-pair/") + name);
    SKIP_IF_ABSENT(path);
    CloudFileInfo info;
    auto r = ReadCloud(path, {}, &info);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(info.format, "pcd binary");
    EXPECT_EQ(r->size(), count);
    EXPECT_EQ(info.width, static_cast<int>(count));
    EXPECT_EQ(info.height, 1);
  }
}

TEST(PcdIoDataTest, MosdOrganizedCompressedWithLabels) {
  const std::pair<const char*, std::set<int>> files[] = {
      {"test0.pcd", {1, 20, 30}},
      {"test20.pcd", {1, 20, 30}},
      {"test26.pcd", {1, 20, 30, 31}},
      {"test35.pcd", {1, 20, 30, 40, 50, 51}},
      {"test45.pcd", {1, 2, 20, 30, 40, 50, 60, 70, 80}}};
  for (const auto& [name, labels] : files) {
    const std::string path = Data3d(std::string("pcl-data/segmentation/mOSD/test/") + name);
    SKIP_IF_ABSENT(path);
    SCOPED_TRACE(name);
    CloudFileInfo info;
    auto r = ReadCloud(path, {}, &info);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(info.format, "pcd binary_compressed");
    EXPECT_EQ(info.fields, (std::vector<std::string>{"label", "x", "y", "z", "rgba"}));
    EXPECT_EQ(info.width, 640);
    EXPECT_EQ(info.height, 480);
    EXPECT_EQ(info.points_in_file, 640u * 480u);
    EXPECT_GT(info.non_finite_dropped, 0u);
    EXPECT_EQ(r->size() + info.non_finite_dropped, 640u * 480u);
    ASSERT_TRUE(r->HasLabels());
    ASSERT_TRUE(r->HasColors());
    // Label 0 marks exactly the pixels without depth (README): none remain.
    std::set<int> found;
    for (const auto& [label, count] : LabelCounts(*r)) found.insert(label);
    EXPECT_EQ(found, labels);
    // Kinect depth 0.5-1.7 m, in metres.
    EXPECT_GT(r->positions.row(2).minCoeff(), 0.2);
    EXPECT_LT(r->positions.row(2).maxCoeff(), 3.0);
    // Kept NaN pixels are the label-0 pixels.
    ReadCloudOptions keep;
    keep.drop_non_finite = false;
    auto all = ReadCloud(path, keep);
    ASSERT_TRUE(all.ok());
    ASSERT_EQ(all->size(), 640u * 480u);
    EXPECT_EQ(LabelCounts(*all)[0], info.non_finite_dropped);
  }
  const std::string unorganized = Data3d("pcl-data/segmentation/mOSD/test/test58.pcd");
  SKIP_IF_ABSENT(unorganized);
  CloudFileInfo info;
  auto r = ReadCloud(unorganized, {}, &info);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->size(), 186764u);
  EXPECT_EQ(info.non_finite_dropped, 0u);
  EXPECT_EQ(info.height, 1);
  EXPECT_EQ(LabelCounts(*r).size(), 23u);
}

TEST(PcdIoDataTest, IsprsLabelledPcdUsesALocalOrigin) {
  const std::string path = Data3d("isprs-filtertest/labeled_pcd/samp11.pcd");
  SKIP_IF_ABSENT(path);
  auto r = ReadCloud(path);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->size(), 38010u);
  auto counts = LabelCounts(*r);
  EXPECT_EQ(counts[0], 21786u);
  EXPECT_EQ(counts[1], 16224u);
  EXPECT_EQ(counts.size(), 2u);
  // UTM coordinates (y about 5.40e6): stored relative to a rounded origin.
  EXPECT_GT(r->origin.y(), 5.3e6);
  EXPECT_EQ(r->origin, r->origin.array().round().matrix());
  EXPECT_LT(r->positions.cwiseAbs().maxCoeff(), 1000.0);
}

TEST(XyzIoDataTest, IsprsReferenceTextWithLabels) {
  const std::pair<const char*, std::array<size_t, 3>> files[] = {
      {"samp11.txt", {38010, 21786, 16224}},
      {"samp12.txt", {52119, 26691, 25428}},
      {"samp54.txt", {8608, 3983, 4625}}};
  for (const auto& [name, expected] : files) {
    const std::string path = Data3d(std::string("isprs-filtertest/original_reference_txt/") + name);
    SKIP_IF_ABSENT(path);
    SCOPED_TRACE(name);
    CloudFileInfo info;
    auto r = ReadCloud(path, {}, &info);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(info.fields, (std::vector<std::string>{"x", "y", "z", "label"}));
    ASSERT_EQ(r->size(), expected[0]);
    auto counts = LabelCounts(*r);
    EXPECT_EQ(counts[0], expected[1]);
    EXPECT_EQ(counts[1], expected[2]);
    EXPECT_NE(r->origin, Eigen::Vector3d::Zero());
  }
  // Full precision survives: first line of samp11 is 512743.63 5403547.33 308.68 0.
  const std::string path = Data3d("isprs-filtertest/original_reference_txt/samp11.txt");
  auto r = ReadCloud(path);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->World(0).x(), 512743.63, 1e-9);
  EXPECT_NEAR(r->World(0).y(), 5403547.33, 1e-9);
  EXPECT_NEAR(r->World(0).z(), 308.68, 1e-9);
}

TEST(PcdIoDataTest, RecognitionClouds) {
  struct Case {
    const char* rel;
    size_t points;
    bool colors;
    const char* format;
  };
  const Case cases[] = {
      {"recognition/pcl-correspondence-grouping/milk.pcd", 12575, true, "pcd binary_compressed"},
      {"recognition/pcl-correspondence-grouping/milk_cartoon_all_small_clorox.pcd", 241407, true,
       "pcd binary_compressed"},
      {"recognition/pcl-test-milk/milk.pcd", 13704, false, "pcd binary_compressed"},
      {"recognition/pcl-ism/ism_test_cat.pcd", 3400, false, "pcd ascii"},
      {"recognition/pcl-ism/ism_train_wolf.pcd", 3400, false, "pcd ascii"},
  };
  for (const Case& c : cases) {
    const std::string path = Data3d(c.rel);
    SKIP_IF_ABSENT(path);
    SCOPED_TRACE(c.rel);
    CloudFileInfo info;
    auto r = ReadCloud(path, {}, &info);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(r->size(), c.points);
    EXPECT_EQ(r->HasColors(), c.colors);
    EXPECT_EQ(info.format, c.format);
  }
  const std::string scene = Data3d("recognition/composed-bunny-scene/scene_bunny_x2.pcd");
  SKIP_IF_ABSENT(scene);
  auto r = ReadCloud(scene);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->size(), 80409u);
  auto counts = LabelCounts(*r);
  EXPECT_EQ(counts[0], 14007u);
  EXPECT_EQ(counts[1], 30379u);
  EXPECT_EQ(counts[2], 36023u);
}

TEST(CloudIoDataTest, BunnyScanRoundTripsThroughEveryFormat) {
  const std::string path = Data3d("bunny/bun045.ply");
  SKIP_IF_ABSENT(path);
  auto r = ReadCloud(path);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  test::TempDir dir;
  for (const char* name : {"b.ply", "b.pcd", "b.xyz"}) {
    ASSERT_TRUE(WriteCloud(dir.Sub(name), *r).ok());
    auto back = ReadCloud(dir.Sub(name));
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    ASSERT_EQ(back->size(), r->size());
    EXPECT_TRUE(back->positions == r->positions) << name;
  }
}

}  // namespace
}  // namespace percept::cloud
