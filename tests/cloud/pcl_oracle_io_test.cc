// PCD I/O checked against PCL: PCL writes (ascii, binary, binary_compressed)
// and we read; we write and PCL reads.
#include <pcl/PCLPointCloud2.h>
#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "percept/cloud/io.h"
#include "test_util.h"

namespace percept::cloud {
namespace {

using test::TempDir;

enum class PclEncoding { kAscii, kBinary, kBinaryCompressed };

template <typename PointT>
void Save(const std::string& path, const pcl::PointCloud<PointT>& cloud, PclEncoding e) {
  int rc = 0;
  switch (e) {
    case PclEncoding::kAscii: rc = pcl::io::savePCDFileASCII(path, cloud); break;
    case PclEncoding::kBinary: rc = pcl::io::savePCDFileBinary(path, cloud); break;
    case PclEncoding::kBinaryCompressed: rc = pcl::io::savePCDFileBinaryCompressed(path, cloud); break;
  }
  ASSERT_EQ(rc, 0) << path;
}

const char* Name(PclEncoding e) {
  return e == PclEncoding::kAscii ? "ascii" : e == PclEncoding::kBinary ? "binary" : "binary_compressed";
}

pcl::PointCloud<pcl::PointXYZRGBNormal> RandomColoured(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-5.0f, 5.0f);
  std::uniform_int_distribution<int> byte(0, 255);
  pcl::PointCloud<pcl::PointXYZRGBNormal> cloud;
  for (size_t i = 0; i < n; ++i) {
    pcl::PointXYZRGBNormal p;
    p.x = u(rng);
    p.y = u(rng);
    p.z = u(rng);
    Eigen::Vector3f nrm(u(rng), u(rng), u(rng));
    nrm.normalize();
    p.normal_x = nrm.x();
    p.normal_y = nrm.y();
    p.normal_z = nrm.z();
    p.r = static_cast<uint8_t>(byte(rng));
    p.g = static_cast<uint8_t>(byte(rng));
    p.b = static_cast<uint8_t>(byte(rng));
    p.a = 255;
    p.curvature = 0.5f;
    cloud.push_back(p);
  }
  return cloud;
}

TEST(PclOraclePcdTest, ReadsPclXyzRgbNormalInEveryEncoding) {
  TempDir dir;
  const auto cloud = RandomColoured(2000, 1);
  for (PclEncoding e : {PclEncoding::kAscii, PclEncoding::kBinary, PclEncoding::kBinaryCompressed}) {
    SCOPED_TRACE(Name(e));
    const std::string path = dir.Sub(std::string(Name(e)) + ".pcd");
    Save(path, cloud, e);
    CloudFileInfo info;
    auto r = ReadCloud(path, {}, &info);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(info.format, std::string("pcd ") + Name(e));
    ASSERT_EQ(r->size(), cloud.size());
    ASSERT_TRUE(r->HasNormals());
    ASSERT_TRUE(r->HasColors());
    EXPECT_FALSE(r->HasIntensities());
    // ASCII goes through PCL's decimal printing: compare to float precision.
    const double tol = e == PclEncoding::kAscii ? 1e-5 : 0.0;
    for (size_t i = 0; i < cloud.size(); ++i) {
      const auto& p = cloud[i];
      const auto k = static_cast<Eigen::Index>(i);
      ASSERT_LE((r->World(i) - Eigen::Vector3d(p.x, p.y, p.z)).cwiseAbs().maxCoeff(), tol) << i;
      ASSERT_LE(std::abs(r->normals(0, k) - p.normal_x), tol + 1e-7) << i;
      ASSERT_LE(std::abs(r->normals(2, k) - p.normal_z), tol + 1e-7) << i;
      ASSERT_EQ(r->colors(0, k), p.r) << i;
      ASSERT_EQ(r->colors(1, k), p.g) << i;
      ASSERT_EQ(r->colors(2, k), p.b) << i;
    }
  }
}

TEST(PclOraclePcdTest, ReadsPclIntensityAndLabels) {
  TempDir dir;
  pcl::PointCloud<pcl::PointXYZINormal> ci;
  pcl::PointCloud<pcl::PointXYZL> cl;
  for (int i = 0; i < 500; ++i) {
    pcl::PointXYZINormal p;
    p.x = 0.01f * i;
    p.y = -0.02f * i;
    p.z = 1.0f;
    p.intensity = 0.5f * i;
    p.normal_x = 0;
    p.normal_y = 0;
    p.normal_z = 1;
    ci.push_back(p);
    pcl::PointXYZL q;
    q.x = p.x;
    q.y = p.y;
    q.z = p.z;
    q.label = static_cast<uint32_t>(i % 7) * 10;
    cl.push_back(q);
  }
  for (PclEncoding e : {PclEncoding::kAscii, PclEncoding::kBinary, PclEncoding::kBinaryCompressed}) {
    SCOPED_TRACE(Name(e));
    Save(dir.Sub("i.pcd"), ci, e);
    Save(dir.Sub("l.pcd"), cl, e);
    auto ri = ReadCloud(dir.Sub("i.pcd"));
    auto rl = ReadCloud(dir.Sub("l.pcd"));
    ASSERT_TRUE(ri.ok()) << ri.status().ToString();
    ASSERT_TRUE(rl.ok()) << rl.status().ToString();
    ASSERT_TRUE(ri->HasIntensities());
    ASSERT_TRUE(rl->HasLabels());
    ASSERT_EQ(ri->size(), 500u);
    ASSERT_EQ(rl->size(), 500u);
    for (Eigen::Index i = 0; i < 500; ++i) {
      EXPECT_FLOAT_EQ(ri->intensities(i), 0.5f * static_cast<float>(i));
      EXPECT_EQ(rl->labels(i), static_cast<int>(i % 7) * 10);
    }
  }
}

TEST(PclOraclePcdTest, ReadsPclOrganizedCloudWithNaN) {
  TempDir dir;
  pcl::PointCloud<pcl::PointXYZRGBA> cloud(40, 30);  // width, height
  size_t valid = 0;
  for (size_t i = 0; i < cloud.size(); ++i) {
    auto& p = cloud[i];
    if (i % 3 == 0) {
      p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
    } else {
      p.x = static_cast<float>(i % 40) * 0.01f;
      p.y = static_cast<float>(i / 40) * 0.01f;
      p.z = 1.5f;
      ++valid;
    }
    p.r = 1;
    p.g = 2;
    p.b = 3;
    p.a = 0;
  }
  cloud.is_dense = false;
  for (PclEncoding e : {PclEncoding::kBinary, PclEncoding::kBinaryCompressed}) {
    SCOPED_TRACE(Name(e));
    Save(dir.Sub("o.pcd"), cloud, e);
    CloudFileInfo info;
    auto r = ReadCloud(dir.Sub("o.pcd"), {}, &info);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(info.width, 40);
    EXPECT_EQ(info.height, 30);
    EXPECT_EQ(info.points_in_file, 1200u);
    EXPECT_EQ(info.non_finite_dropped, 1200u - valid);
    ASSERT_EQ(r->size(), valid);
    EXPECT_EQ(r->colors.col(0), (Eigen::Matrix<uint8_t, 3, 1>(1, 2, 3)));
    ReadCloudOptions keep;
    keep.drop_non_finite = false;
    auto all = ReadCloud(dir.Sub("o.pcd"), keep);
    ASSERT_TRUE(all.ok());
    EXPECT_EQ(all->size(), 1200u);
  }
}

// Finds a field of a PCLPointCloud2 and reads point i's value as double.
double FieldValue(const pcl::PCLPointCloud2& c, const std::string& name, size_t i) {
  for (const auto& f : c.fields) {
    if (f.name != name) continue;
    const uint8_t* p = &c.data[i * c.point_step + f.offset];
    switch (f.datatype) {
      case pcl::PCLPointField::FLOAT64: { double v; std::memcpy(&v, p, 8); return v; }
      case pcl::PCLPointField::FLOAT32: { float v; std::memcpy(&v, p, 4); return v; }
      case pcl::PCLPointField::UINT32: { uint32_t v; std::memcpy(&v, p, 4); return v; }
      case pcl::PCLPointField::INT32: { int32_t v; std::memcpy(&v, p, 4); return v; }
      default: break;
    }
  }
  ADD_FAILURE() << "no field " << name;
  return std::numeric_limits<double>::quiet_NaN();
}

TEST(PclOraclePcdTest, PclReadsWhatWeWrite) {
  TempDir dir;
  PointSet ps;
  const Eigen::Index n = 300;
  ps.positions.resize(3, n);
  ps.normals.resize(3, n);
  ps.colors.resize(3, n);
  ps.intensities.resize(n);
  ps.labels.resize(n);
  ps.origin = Eigen::Vector3d(5e5, 5.4e6, 300);  // large world coordinates
  for (Eigen::Index i = 0; i < n; ++i) {
    ps.positions.col(i) << 0.001 * i, -0.0005 * i, 0.25;
    ps.normals.col(i) << 0, 1, 0;
    ps.colors.col(i) << static_cast<uint8_t>(i), 7, static_cast<uint8_t>(255 - i % 256);
    ps.intensities(i) = static_cast<float>(i) * 0.125f;
    ps.labels(i) = static_cast<int>(i % 5);
  }
  for (const bool binary : {true, false}) {
    SCOPED_TRACE(binary ? "binary" : "ascii");
    WriteCloudOptions w;
    w.binary = binary;
    const std::string path = dir.Sub("ours.pcd");
    ASSERT_TRUE(WriteCloud(path, ps, w).ok());
    pcl::PCLPointCloud2 c;
    ASSERT_EQ(pcl::io::loadPCDFile(path, c), 0);
    EXPECT_EQ(c.width, static_cast<uint32_t>(n));
    EXPECT_EQ(c.height, 1u);
    for (Eigen::Index i = 0; i < n; i += 37) {
      const auto k = static_cast<size_t>(i);
      const Eigen::Vector3d w = ps.World(k);
      EXPECT_EQ(FieldValue(c, "x", k), w.x());  // float64: exact
      EXPECT_EQ(FieldValue(c, "y", k), w.y());
      EXPECT_EQ(FieldValue(c, "z", k), w.z());
      EXPECT_EQ(FieldValue(c, "normal_y", k), 1.0);
      const auto rgb = static_cast<uint32_t>(FieldValue(c, "rgb", k));
      EXPECT_EQ((rgb >> 16) & 0xff, ps.colors(0, i));
      EXPECT_EQ((rgb >> 8) & 0xff, 7u);
      EXPECT_EQ(rgb & 0xff, ps.colors(2, i));
      EXPECT_EQ(FieldValue(c, "intensity", k), ps.intensities(i));
      EXPECT_EQ(FieldValue(c, "label", k), ps.labels(i));
    }
    // The typed route PCL users take: labels and colours arrive (x y z are
    // float64 in our files, so they go through PCLPointCloud2 above).
    pcl::PointCloud<pcl::PointXYZRGBL> typed;
    const auto verbosity = pcl::console::getVerbosityLevel();
    pcl::console::setVerbosityLevel(pcl::console::L_ERROR);  // "no match for field x"
    pcl::fromPCLPointCloud2(c, typed);
    pcl::console::setVerbosityLevel(verbosity);
    ASSERT_EQ(typed.size(), static_cast<size_t>(n));
    EXPECT_EQ(typed[10].label, static_cast<uint32_t>(ps.labels(10)));
    EXPECT_EQ(typed[10].r, ps.colors(0, 10));
  }
}

}  // namespace
}  // namespace percept::cloud
