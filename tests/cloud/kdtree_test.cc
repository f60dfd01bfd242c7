#include "percept/cloud/kdtree.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <utility>
#include <vector>

namespace percept::cloud {
namespace {

Eigen::Matrix3Xd RandomCloud(std::mt19937_64& rng, int n, double extent = 1.0) {
  std::uniform_real_distribution<double> u(-extent, extent);
  Eigen::Matrix3Xd p(3, n);
  for (int i = 0; i < n; ++i) p.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return p;
}

// Squared distances from q to every finite point, ascending, with indices.
std::vector<std::pair<double, int>> BruteForce(const Eigen::Matrix3Xd& points,
                                               const Eigen::Vector3d& q) {
  std::vector<std::pair<double, int>> all;
  for (int i = 0; i < points.cols(); ++i) {
    if (!points.col(i).allFinite()) continue;
    const Eigen::Vector3d d = points.col(i) - q;
    all.emplace_back(d.x() * d.x() + d.y() * d.y() + d.z() * d.z(), i);
  }
  std::sort(all.begin(), all.end());
  return all;
}

// Checks Nearest, Knn and Radius for one query against brute force.
void CheckQuery(const KdTree& tree, const Eigen::Matrix3Xd& points, const Eigen::Vector3d& q, int k,
                double max_dist_sq, double radius) {
  const auto all = BruteForce(points, q);
  // Nearest (distance exact; the index is one of the points at that distance).
  double d2 = -1;
  const int nn = tree.Nearest(q, max_dist_sq, &d2);
  if (all.empty() || all[0].first > max_dist_sq) {
    EXPECT_EQ(nn, -1);
  } else {
    ASSERT_GE(nn, 0);
    EXPECT_EQ(d2, all[0].first);
    EXPECT_EQ((points.col(nn) - q).squaredNorm(), (points.col(all[0].second) - q).squaredNorm());
  }
  // NearestFrom: the same distance from any hint.
  for (int hint :
       {0, static_cast<int>(points.cols()) / 2, nn, -1, static_cast<int>(points.cols()) + 5}) {
    double h2 = -1;
    const int hn = tree.NearestFrom(q, hint, max_dist_sq, &h2);
    if (nn < 0) {
      EXPECT_EQ(hn, -1) << hint;
    } else {
      ASSERT_GE(hn, 0) << hint;
      EXPECT_EQ(h2, d2) << hint;
    }
  }
  // Knn with a distance limit.
  std::vector<int> idx;
  std::vector<double> dist;
  tree.Knn(q, k, &idx, &dist, max_dist_sq);
  size_t expected = 0;
  while (expected < all.size() && expected < static_cast<size_t>(k) &&
         all[expected].first <= max_dist_sq) {
    ++expected;
  }
  ASSERT_EQ(idx.size(), expected);
  ASSERT_EQ(dist.size(), expected);
  for (size_t i = 0; i < expected; ++i) {
    EXPECT_EQ(dist[i], all[i].first) << i;
    const Eigen::Vector3d d = points.col(idx[i]) - q;
    EXPECT_EQ(d.x() * d.x() + d.y() * d.y() + d.z() * d.z(), dist[i]);
  }
  // KnnFrom: the same distances from any hint.
  for (int hint : {0, static_cast<int>(points.cols()) / 3, nn, -1}) {
    std::vector<int> hidx;
    std::vector<double> hdist;
    tree.KnnFrom(q, hint, k, &hidx, &hdist, max_dist_sq);
    ASSERT_EQ(hdist.size(), expected) << hint;
    for (size_t i = 0; i < expected; ++i) EXPECT_EQ(hdist[i], all[i].first) << hint << " " << i;
  }
  // Radius: the set of indices within the radius, exactly.
  std::vector<int> ridx;
  std::vector<double> rdist;
  tree.Radius(q, radius, &ridx, &rdist, /*sorted=*/true);
  std::vector<int> want;
  for (const auto& [dd, i] : all) {
    if (dd <= radius * radius) want.push_back(i);
  }
  ASSERT_EQ(ridx.size(), want.size());
  for (size_t i = 1; i < rdist.size(); ++i) EXPECT_LE(rdist[i - 1], rdist[i]);
  std::vector<int> got = ridx;
  std::sort(got.begin(), got.end());
  std::sort(want.begin(), want.end());
  EXPECT_EQ(got, want);
  // Radius capped: the closest max_results, sorted.
  tree.Radius(q, radius, &ridx, &rdist, false, 5);
  ASSERT_EQ(ridx.size(), std::min<size_t>(5, want.size()));
  for (size_t i = 0; i < ridx.size(); ++i) EXPECT_EQ(rdist[i], all[i].first);
}

TEST(KdTreeTest, MatchesBruteForceOnRandomClouds) {
  std::mt19937_64 rng(1);
  for (int n : {2, 7, 13, 100, 2000}) {
    for (int leaf : {1, 3, 12, 40}) {
      const Eigen::Matrix3Xd points = RandomCloud(rng, n);
      const KdTree tree(points, leaf);
      EXPECT_EQ(tree.size(), static_cast<size_t>(n));
      for (int t = 0; t < 40; ++t) {
        // Queries inside and outside the cloud's box.
        const Eigen::Vector3d q = RandomCloud(rng, 1, 1.5).col(0);
        CheckQuery(tree, points, q, 1 + t % 9, std::numeric_limits<double>::infinity(), 0.3);
        CheckQuery(tree, points, q, 20, 0.05, 0.2);
      }
    }
  }
}

TEST(KdTreeTest, LargeK) {
  // Above 64 neighbours the k best are kept in a heap instead of a sorted
  // array: both must agree with brute force.
  std::mt19937_64 rng(7);
  const Eigen::Matrix3Xd points = RandomCloud(rng, 3000);
  const KdTree tree(points, 10);
  for (int k : {63, 64, 65, 100, 700, 5000}) {
    for (int t = 0; t < 10; ++t) {
      const Eigen::Vector3d q = RandomCloud(rng, 1, 1.2).col(0);
      CheckQuery(tree, points, q, k, std::numeric_limits<double>::infinity(), 0.25);
      CheckQuery(tree, points, q, k, 0.09, 0.3);
    }
  }
}

TEST(KdTreeTest, ParallelBuildGivesTheSameTree) {
  std::mt19937_64 rng(8);
  const Eigen::Matrix3Xd points = RandomCloud(rng, 70000);
  const KdTree one(points, 12, 1);
  for (int threads : {2, 3, 0}) {
    const KdTree many(points, 12, threads);
    ASSERT_EQ(many.size(), one.size());
    for (int t = 0; t < 200; ++t) {
      const Eigen::Vector3d q = RandomCloud(rng, 1, 1.1).col(0);
      std::vector<int> ia, ib;
      std::vector<double> da, db;
      one.Knn(q, 7, &ia, &da);
      many.Knn(q, 7, &ib, &db);
      EXPECT_EQ(ia, ib);  // same tree, same tie-breaking
      EXPECT_EQ(da, db);
      const int hint = static_cast<int>(t * 331 % points.cols());
      double d1 = -1, d2 = -1;
      EXPECT_EQ(one.NearestFrom(q, hint, 0.01, &d1), many.NearestFrom(q, hint, 0.01, &d2));
      EXPECT_EQ(d1, d2);
    }
    CheckQuery(many, points, points.col(5), 12, std::numeric_limits<double>::infinity(), 0.05);
  }
}

TEST(KdTreeTest, QueriesAtDataPointsFindThemselves) {
  std::mt19937_64 rng(2);
  const Eigen::Matrix3Xd points = RandomCloud(rng, 500);
  const KdTree tree(points);
  for (int i = 0; i < points.cols(); ++i) {
    double d2 = -1;
    EXPECT_EQ(tree.Nearest(points.col(i), 0.0, &d2), i);
    EXPECT_EQ(d2, 0.0);
  }
}

TEST(KdTreeTest, Duplicates) {
  std::mt19937_64 rng(3);
  // 300 copies of 3 distinct points, plus every point of a small grid twice.
  Eigen::Matrix3Xd points(3, 900 + 2 * 27);
  for (int i = 0; i < 900; ++i) points.col(i) = Eigen::Vector3d(i % 3, 0.5, -1);
  int c = 900;
  for (int rep = 0; rep < 2; ++rep) {
    for (int x = 0; x < 3; ++x)
      for (int y = 0; y < 3; ++y)
        for (int z = 0; z < 3; ++z) points.col(c++) = Eigen::Vector3d(x, y, z) * 0.25;
  }
  for (int leaf : {1, 4, 12}) {
    const KdTree tree(points, leaf);
    EXPECT_EQ(tree.size(), points.cols());
    for (int t = 0; t < 60; ++t) {
      const Eigen::Vector3d q = RandomCloud(rng, 1, 2.0).col(0);
      CheckQuery(tree, points, q, 1 + t % 25, std::numeric_limits<double>::infinity(), 0.6);
    }
    // All copies at a duplicated point are within radius 0.
    std::vector<int> idx;
    std::vector<double> d2;
    tree.Radius(Eigen::Vector3d(1, 0.5, -1), 0.0, &idx, &d2);
    EXPECT_EQ(idx.size(), 300u);
    tree.Knn(Eigen::Vector3d(0.25, 0.25, 0.25), 4, &idx, &d2);
    ASSERT_EQ(idx.size(), 4u);
    EXPECT_EQ(d2[0], 0.0);
    EXPECT_EQ(d2[1], 0.0);
    EXPECT_GT(d2[2], 0.0);
  }
}

TEST(KdTreeTest, AllPointsIdentical) {
  const Eigen::Matrix3Xd points = Eigen::Vector3d(1, 2, 3).replicate(1, 1000);
  const KdTree tree(points);
  std::vector<int> idx;
  std::vector<double> d2;
  tree.Knn(Eigen::Vector3d(1, 2, 4), 10, &idx, &d2);
  ASSERT_EQ(idx.size(), 10u);
  for (double d : d2) EXPECT_EQ(d, 1.0);
  tree.Radius(Eigen::Vector3d(1, 2, 4), 1.0, &idx, &d2);
  EXPECT_EQ(idx.size(), 1000u);
  tree.Radius(Eigen::Vector3d(1, 2, 4), 0.999, &idx, &d2);
  EXPECT_TRUE(idx.empty());
}

TEST(KdTreeTest, OnePoint) {
  const Eigen::Matrix3Xd points = Eigen::Vector3d(1, 0, 0);
  const KdTree tree(points);
  EXPECT_EQ(tree.size(), 1u);
  double d2 = -1;
  EXPECT_EQ(tree.Nearest(Eigen::Vector3d(0, 0, 0), 10, &d2), 0);
  EXPECT_EQ(d2, 1.0);
  // max_dist_sq is inclusive.
  EXPECT_EQ(tree.Nearest(Eigen::Vector3d(0, 0, 0), 1.0, &d2), 0);
  EXPECT_EQ(tree.Nearest(Eigen::Vector3d(0, 0, 0), 0.999, &d2), -1);
  std::vector<int> idx;
  std::vector<double> dist;
  tree.Knn(Eigen::Vector3d(0, 0, 0), 5, &idx, &dist);
  EXPECT_EQ(idx, std::vector<int>{0});
  tree.Radius(Eigen::Vector3d(0, 0, 0), 1.0, &idx, &dist);
  EXPECT_EQ(idx, std::vector<int>{0});
  tree.Radius(Eigen::Vector3d(0, 0, 0), 0.5, &idx, &dist);
  EXPECT_TRUE(idx.empty());
}

TEST(KdTreeTest, NearestFromFollowsMovingQueries) {
  // As in ICP: queries drift a little, each hinted with the previous answer.
  std::mt19937_64 rng(6);
  const Eigen::Matrix3Xd points = RandomCloud(rng, 5000);
  const KdTree tree(points, 8);
  std::normal_distribution<double> step(0, 0.01);
  for (int walk = 0; walk < 20; ++walk) {
    Eigen::Vector3d q = RandomCloud(rng, 1).col(0);
    int hint = -1;
    for (int t = 0; t < 50; ++t) {
      q += Eigen::Vector3d(step(rng), step(rng), step(rng));
      double d2 = -1, want = -1;
      hint = tree.NearestFrom(q, hint, 0.01, &d2);
      const int nn = tree.Nearest(q, 0.01, &want);
      ASSERT_EQ(hint >= 0, nn >= 0);
      if (nn >= 0) {
        EXPECT_EQ(d2, want);
      }
    }
  }
}

TEST(KdTreeTest, EmptyTree) {
  const KdTree empty_default;
  const KdTree empty(Eigen::Matrix3Xd(3, 0));
  for (const KdTree* tree : {&empty_default, &empty}) {
    EXPECT_TRUE(tree->empty());
    EXPECT_EQ(tree->size(), 0u);
    double d2 = 7;
    EXPECT_EQ(tree->Nearest(Eigen::Vector3d::Zero(), 1e30, &d2), -1);
    EXPECT_EQ(tree->NearestFrom(Eigen::Vector3d::Zero(), 0, 1e30, &d2), -1);
    EXPECT_EQ(d2, 7);
    std::vector<int> idx = {1};
    std::vector<double> dist = {1};
    tree->Knn(Eigen::Vector3d::Zero(), 3, &idx, &dist);
    EXPECT_TRUE(idx.empty());
    EXPECT_TRUE(dist.empty());
    tree->Radius(Eigen::Vector3d::Zero(), 1e10, &idx, &dist);
    EXPECT_TRUE(idx.empty());
  }
}

TEST(KdTreeTest, NonFinitePointsAndQueries) {
  std::mt19937_64 rng(4);
  Eigen::Matrix3Xd points = RandomCloud(rng, 200);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int i = 0; i < 200; i += 7)
    points(i % 3, i) = i % 2 ? nan : std::numeric_limits<double>::infinity();
  const KdTree tree(points, 5);
  EXPECT_EQ(tree.size(), 200u - 29u);
  for (int t = 0; t < 50; ++t) {
    const Eigen::Vector3d q = RandomCloud(rng, 1).col(0);
    CheckQuery(tree, points, q, 8, std::numeric_limits<double>::infinity(), 0.4);
  }
  double d2;
  EXPECT_EQ(tree.Nearest(Eigen::Vector3d(nan, 0, 0), 1e30, &d2), -1);
  std::vector<int> idx;
  std::vector<double> dist;
  tree.Knn(Eigen::Vector3d(0, nan, 0), 3, &idx, &dist);
  EXPECT_TRUE(idx.empty());
}

TEST(KdTreeTest, MaxDistanceLimits) {
  std::mt19937_64 rng(5);
  const Eigen::Matrix3Xd points = RandomCloud(rng, 3000);
  const KdTree tree(points);
  for (double max_d2 : {0.0, 1e-6, 1e-4, 1e-3, 0.01, 0.1}) {
    for (int t = 0; t < 100; ++t) {
      const Eigen::Vector3d q = RandomCloud(rng, 1, 1.2).col(0);
      CheckQuery(tree, points, q, 10, max_d2, std::sqrt(max_d2));
    }
  }
  // A query far outside the box is rejected by the box distance alone.
  double d2;
  EXPECT_EQ(tree.Nearest(Eigen::Vector3d(10, 0, 0), 80.0, &d2), -1);
  EXPECT_GE(tree.Nearest(Eigen::Vector3d(10, 0, 0), 85.0, &d2), 0);
}

}  // namespace
}  // namespace percept::cloud
