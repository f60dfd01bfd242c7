// Tests for percept/core/point_set.h: Resize, Select and ShiftOrigin keep
// world coordinates and attributes; Check catches mismatched sizes.
#include "percept/core/point_set.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace percept {
namespace {

// Point i sits at world (1000 + i, -2 * i, 0.5 * i) + origin offset; every
// attribute encodes i so a mix-up is visible.
PointSet MakePoints(size_t n, const Eigen::Vector3d& origin, bool attributes) {
  PointSet p;
  p.origin = origin;
  const auto cols = static_cast<Eigen::Index>(n);
  p.positions.resize(3, cols);
  if (attributes) {
    p.normals.resize(3, cols);
    p.colors.resize(3, cols);
    p.intensities.resize(cols);
    p.labels.resize(cols);
  }
  for (Eigen::Index i = 0; i < cols; ++i) {
    const double d = static_cast<double>(i);
    p.positions.col(i) = Eigen::Vector3d(1000.0 + d, -2.0 * d, 0.5 * d);
    if (attributes) {
      p.normals.col(i) = Eigen::Vector3f(0.f, 0.f, static_cast<float>(i));
      p.colors.col(i) = Eigen::Matrix<uint8_t, 3, 1>(
          static_cast<uint8_t>(i), static_cast<uint8_t>(2 * i),
          static_cast<uint8_t>(255 - i));
      p.intensities(i) = 0.25f * static_cast<float>(i);
      p.labels(i) = static_cast<int>(10 * i - 7);
    }
  }
  return p;
}

// Checks that point j of `p` is point i of MakePoints(.., origin, true).
void ExpectIsPoint(const PointSet& p, size_t j, size_t i,
                   const Eigen::Vector3d& made_origin) {
  SCOPED_TRACE("point " + std::to_string(j) + " should be original " +
               std::to_string(i));
  const double d = static_cast<double>(i);
  const Eigen::Vector3d world =
      Eigen::Vector3d(1000.0 + d, -2.0 * d, 0.5 * d) + made_origin;
  EXPECT_NEAR((p.World(j) - world).norm(), 0.0, 1e-9 * (1.0 + world.norm()));
  const auto c = static_cast<Eigen::Index>(j);
  if (p.HasNormals()) {
    EXPECT_EQ(p.normals(2, c), static_cast<float>(i));
  }
  if (p.HasColors()) {
    EXPECT_EQ(p.colors(0, c), static_cast<uint8_t>(i));
    EXPECT_EQ(p.colors(1, c), static_cast<uint8_t>(2 * i));
    EXPECT_EQ(p.colors(2, c), static_cast<uint8_t>(255 - i));
  }
  if (p.HasIntensities()) {
    EXPECT_EQ(p.intensities(c), 0.25f * static_cast<float>(i));
  }
  if (p.HasLabels()) {
    EXPECT_EQ(p.labels(c), static_cast<int>(i) * 10 - 7);
  }
}

TEST(PointSetTest, EmptyByDefault) {
  PointSet p;
  EXPECT_TRUE(p.empty());
  EXPECT_EQ(p.size(), 0u);
  EXPECT_FALSE(p.HasNormals());
  EXPECT_FALSE(p.HasColors());
  EXPECT_FALSE(p.HasIntensities());
  EXPECT_FALSE(p.HasLabels());
  EXPECT_TRUE(p.origin.isZero());
  EXPECT_TRUE(p.Check().ok());
}

TEST(PointSetTest, WorldAddsOrigin) {
  PointSet p;
  p.origin = Eigen::Vector3d(500000.0, 4000000.0, 250.0);
  p.positions.resize(3, 1);
  p.positions.col(0) = Eigen::Vector3d(1.5, -2.25, 3.0);
  const Eigen::Vector3d w = p.World(0);
  EXPECT_DOUBLE_EQ(w.x(), 500001.5);
  EXPECT_DOUBLE_EQ(w.y(), 3999997.75);
  EXPECT_DOUBLE_EQ(w.z(), 253.0);
}

TEST(PointSetTest, ResizeShrinkKeepsLeadingPointsAndAttributes) {
  const Eigen::Vector3d origin(10.0, 20.0, 30.0);
  PointSet p = MakePoints(10, origin, true);
  p.Resize(4);
  EXPECT_EQ(p.size(), 4u);
  EXPECT_EQ(p.normals.cols(), 4);
  EXPECT_EQ(p.colors.cols(), 4);
  EXPECT_EQ(p.intensities.size(), 4);
  EXPECT_EQ(p.labels.size(), 4);
  EXPECT_TRUE(p.Check().ok()) << p.Check().message();
  EXPECT_EQ(p.origin, origin);
  for (size_t i = 0; i < 4; ++i) ExpectIsPoint(p, i, i, origin);
}

TEST(PointSetTest, ResizeGrowKeepsExistingPoints) {
  const Eigen::Vector3d origin(-5.0, 0.0, 7.0);
  PointSet p = MakePoints(3, origin, true);
  p.Resize(8);
  EXPECT_EQ(p.size(), 8u);
  EXPECT_EQ(p.normals.cols(), 8);
  EXPECT_EQ(p.colors.cols(), 8);
  EXPECT_EQ(p.intensities.size(), 8);
  EXPECT_EQ(p.labels.size(), 8);
  EXPECT_TRUE(p.Check().ok()) << p.Check().message();
  for (size_t i = 0; i < 3; ++i) ExpectIsPoint(p, i, i, origin);
}

TEST(PointSetTest, ResizeDoesNotAddAbsentAttributes) {
  PointSet p = MakePoints(5, Eigen::Vector3d::Zero(), false);
  p.colors.resize(3, 5);
  p.colors.setConstant(9);
  p.Resize(2);
  EXPECT_EQ(p.size(), 2u);
  EXPECT_FALSE(p.HasNormals());
  EXPECT_FALSE(p.HasIntensities());
  EXPECT_FALSE(p.HasLabels());
  ASSERT_TRUE(p.HasColors());
  EXPECT_EQ(p.colors.cols(), 2);
  EXPECT_EQ(p.colors(1, 1), 9);
  EXPECT_TRUE(p.Check().ok());
  p.Resize(0);
  EXPECT_TRUE(p.empty());
}

TEST(PointSetTest, ShiftOriginKeepsWorldCoordinates) {
  // Georeferenced coordinates, where a float (or a careless double) loses
  // precision.
  const Eigen::Vector3d origin(0.0, 0.0, 0.0);
  PointSet p = MakePoints(20, origin, true);
  p.positions.colwise() += Eigen::Vector3d(654321.125, 5432109.5, 312.75);
  std::vector<Eigen::Vector3d> before;
  for (size_t i = 0; i < p.size(); ++i) before.push_back(p.World(i));

  const Eigen::Vector3d new_origin(654000.0, 5432000.0, 300.0);
  p.ShiftOrigin(new_origin);
  EXPECT_EQ(p.origin, new_origin);
  for (size_t i = 0; i < p.size(); ++i) {
    EXPECT_NEAR((p.World(i) - before[i]).norm(), 0.0, 1e-8) << i;
  }
  // Relative positions are now small.
  EXPECT_LT(p.positions.cwiseAbs().maxCoeff(), 2000.0);
  EXPECT_NEAR(p.positions(0, 0), 654321.125 + 1000.0 - 654000.0, 1e-9);

  // Shifting again (back to zero) restores the absolute positions.
  p.ShiftOrigin(Eigen::Vector3d::Zero());
  for (size_t i = 0; i < p.size(); ++i) {
    EXPECT_NEAR(
        (p.positions.col(static_cast<Eigen::Index>(i)) - before[i]).norm(), 0.0,
        1e-8);
  }
  // Attributes are untouched.
  for (size_t i = 0; i < p.size(); ++i) {
    EXPECT_EQ(p.labels(static_cast<Eigen::Index>(i)),
              static_cast<int>(i) * 10 - 7);
  }
}

TEST(PointSetTest, SelectKeepsChosenPointsInOrder) {
  const Eigen::Vector3d origin(100.0, -50.0, 2.0);
  PointSet p = MakePoints(7, origin, true);
  const std::vector<bool> mask = {true, false, false, true, true, false, true};
  PointSet s = p.Select(mask);
  ASSERT_EQ(s.size(), 4u);
  EXPECT_EQ(s.origin, origin);
  EXPECT_TRUE(s.Check().ok()) << s.Check().message();
  EXPECT_TRUE(s.HasNormals());
  EXPECT_TRUE(s.HasColors());
  EXPECT_TRUE(s.HasIntensities());
  EXPECT_TRUE(s.HasLabels());
  const std::vector<size_t> kept = {0, 3, 4, 6};
  for (size_t j = 0; j < kept.size(); ++j) ExpectIsPoint(s, j, kept[j], origin);
  // The source is unchanged.
  EXPECT_EQ(p.size(), 7u);
  ExpectIsPoint(p, 1, 1, origin);
}

TEST(PointSetTest, SelectWithoutAttributes) {
  PointSet p = MakePoints(4, Eigen::Vector3d(1.0, 2.0, 3.0), false);
  PointSet s = p.Select({false, true, false, true});
  ASSERT_EQ(s.size(), 2u);
  EXPECT_FALSE(s.HasNormals());
  EXPECT_FALSE(s.HasColors());
  EXPECT_FALSE(s.HasIntensities());
  EXPECT_FALSE(s.HasLabels());
  EXPECT_EQ(s.World(0), Eigen::Vector3d(1001.0 + 1.0, -2.0 + 2.0, 0.5 + 3.0));
  EXPECT_EQ(s.World(1), Eigen::Vector3d(1003.0 + 1.0, -6.0 + 2.0, 1.5 + 3.0));
}

TEST(PointSetTest, SelectNoneAndAll) {
  const Eigen::Vector3d origin(0.0, 1.0, 0.0);
  PointSet p = MakePoints(5, origin, true);
  PointSet none = p.Select(std::vector<bool>(5, false));
  EXPECT_TRUE(none.empty());
  EXPECT_TRUE(none.Check().ok());
  PointSet all = p.Select(std::vector<bool>(5, true));
  ASSERT_EQ(all.size(), 5u);
  for (size_t i = 0; i < 5; ++i) ExpectIsPoint(all, i, i, origin);
}

TEST(PointSetTest, CheckCatchesMismatchedAttributes) {
  const PointSet good = MakePoints(6, Eigen::Vector3d::Zero(), true);
  ASSERT_TRUE(good.Check().ok()) << good.Check().message();

  struct Case {
    const char* name;
    void (*mutate)(PointSet*);
  };
  const Case cases[] = {
      {"normals", [](PointSet* p) { p->normals.conservativeResize(3, 5); }},
      {"colors", [](PointSet* p) { p->colors.conservativeResize(3, 7); }},
      {"intensities",
       [](PointSet* p) { p->intensities.conservativeResize(2); }},
      {"labels", [](PointSet* p) { p->labels.conservativeResize(9); }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    PointSet p = good;
    c.mutate(&p);
    const Status s = p.Check();
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition);
    EXPECT_NE(s.message().find(c.name), std::string::npos) << s.message();
  }
}

TEST(PointSetTest, CheckCatchesAttributesWithoutPositions) {
  PointSet p;
  p.labels.resize(3);
  p.labels.setZero();
  EXPECT_FALSE(p.Check().ok());
}

}  // namespace
}  // namespace percept
