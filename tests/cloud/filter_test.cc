#include "percept/cloud/filter.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

namespace percept::cloud {
namespace {

PointSet Grid(int n, double spacing) {
  PointSet p;
  p.positions.resize(3, n * n * n);
  Eigen::Index c = 0;
  for (int x = 0; x < n; ++x)
    for (int y = 0; y < n; ++y)
      for (int z = 0; z < n; ++z) p.positions.col(c++) = Eigen::Vector3d(x, y, z) * spacing;
  return p;
}

TEST(FilterTest, RemoveNonFiniteDropsNaNAndInfPositionsAndNormals) {
  PointSet p = Grid(2, 1.0);
  p.normals = Eigen::Matrix3Xf::Constant(3, 8, 0.0f);
  p.normals.row(2).setOnes();
  p.positions(0, 1) = std::numeric_limits<double>::quiet_NaN();
  p.positions(2, 4) = std::numeric_limits<double>::infinity();
  p.normals(1, 6) = std::numeric_limits<float>::quiet_NaN();
  const PointSet out = RemoveNonFinite(p);
  EXPECT_EQ(out.size(), 5u);
  EXPECT_TRUE(out.positions.allFinite());
  EXPECT_TRUE(out.normals.allFinite());
}

TEST(FilterTest, VoxelDownsampleAveragesEachVoxel) {
  // A 4x4x4 grid of spacing 0.25 in voxels of 0.5: 8 voxels of 8 points each.
  PointSet p = Grid(4, 0.25);
  p.colors.resize(3, 64);
  p.labels.resize(64);
  for (Eigen::Index i = 0; i < 64; ++i) {
    p.colors.col(i) << static_cast<uint8_t>(i % 2 ? 100 : 200), 0, 255;
    p.labels(i) = i < 60 ? 7 : 3;
  }
  StatusOr<PointSet> out = VoxelDownsample(p, 0.5);
  ASSERT_TRUE(out.ok()) << out.status().message();
  ASSERT_EQ(out->size(), 8u);
  for (Eigen::Index i = 0; i < 8; ++i) {
    // Centroids at 0.125 or 0.625 on every axis.
    for (int d = 0; d < 3; ++d) {
      const double v = out->positions(d, i);
      EXPECT_TRUE(std::abs(v - 0.125) < 1e-12 || std::abs(v - 0.625) < 1e-12) << v;
    }
    EXPECT_EQ(out->colors(0, i), 150);
    EXPECT_EQ(out->labels(i), 7);  // the majority in every voxel
  }
}

TEST(FilterTest, VoxelDownsampleRejectsBadSizes) {
  const PointSet p = Grid(2, 1.0);
  EXPECT_EQ(VoxelDownsample(p, 0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(VoxelDownsample(p, -1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(VoxelDownsample(p, std::nan("")).status().code(), StatusCode::kInvalidArgument);
  PointSet far = p;
  far.positions(0, 0) = 1e9;
  StatusOr<PointSet> r = VoxelDownsample(far, 1e-4);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("too fine"), std::string::npos) << r.status().message();
}

TEST(FilterTest, OutlierFiltersRemoveIsolatedPoints) {
  PointSet p = Grid(6, 0.01);  // 216 points, 1 cm apart
  const Eigen::Index n = p.positions.cols();
  p.positions.conservativeResize(3, n + 3);
  p.positions.col(n) = Eigen::Vector3d(1, 1, 1);
  p.positions.col(n + 1) = Eigen::Vector3d(-1, 0.5, 0);
  p.positions.col(n + 2) = Eigen::Vector3d(0.3, -2, 0.1);
  StatusOr<PointSet> sor = StatisticalOutlierRemoval(p, 8, 1.0, 2);
  ASSERT_TRUE(sor.ok()) << sor.status().message();
  EXPECT_EQ(sor->size(), 216u);
  EXPECT_LT(sor->positions.maxCoeff(), 0.051);
  StatusOr<PointSet> ror = RadiusOutlierRemoval(p, 0.012, 2, 2);
  ASSERT_TRUE(ror.ok()) << ror.status().message();
  EXPECT_EQ(ror->size(), 216u);
  // Corners of the grid have 3 neighbours within 1.2 cm: asking for 4 drops the 8 corners.
  StatusOr<PointSet> strict = RadiusOutlierRemoval(p, 0.012, 4, 2);
  ASSERT_TRUE(strict.ok());
  EXPECT_EQ(strict->size(), 216u - 8u);
  EXPECT_EQ(StatisticalOutlierRemoval(p, 0, 1.0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(RadiusOutlierRemoval(p, 0, 1).status().code(), StatusCode::kInvalidArgument);
}

TEST(FilterTest, CropBoxUsesWorldCoordinates) {
  PointSet p = Grid(3, 1.0);  // 0, 1, 2 per axis
  p.ShiftOrigin(Eigen::Vector3d(1e7, 0, 0));  // world unchanged
  StatusOr<PointSet> in = CropBox(p, Eigen::Vector3d(-0.5, -0.5, -0.5), Eigen::Vector3d(1, 1, 1));
  ASSERT_TRUE(in.ok());
  EXPECT_EQ(in->size(), 8u);
  StatusOr<PointSet> out =
      CropBox(p, Eigen::Vector3d(-0.5, -0.5, -0.5), Eigen::Vector3d(1, 1, 1), true);
  ASSERT_TRUE(out.ok());
  EXPECT_EQ(out->size(), 27u - 8u);
  EXPECT_EQ(out->origin, p.origin);
  EXPECT_EQ(CropBox(p, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 1)).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace percept::cloud
