// A k-d tree over 3D points for exact nearest-neighbour, k-nearest and radius
// queries: the inner loop of ICP, normals, filters and descriptors. Built once
// (O(n log n)), immutable, safe to query from many threads.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace percept::cloud {

class KdTree {
 public:
  KdTree() = default;
  // Copies the points (columns); indices returned by queries are column
  // indices into `points`. Non-finite points are never returned. `threads`
  // (0 = all cores) build the upper subtrees in parallel; the tree is the
  // same for any count.
  explicit KdTree(const Eigen::Matrix3Xd& points, int leaf_size = 12, int threads = 1);

  // The number of (finite) points indexed.
  size_t size() const { return num_points_; }
  bool empty() const { return num_points_ == 0; }

  // The nearest point with squared distance <= max_dist_sq. Returns its index
  // and sets *dist_sq, or returns -1.
  int Nearest(const Eigen::Vector3d& query, double max_dist_sq, double* dist_sq) const;

  // The same answer as Nearest, found by starting at the leaf that holds
  // point `hint` (any column index; e.g. the answer for a nearby earlier
  // query) and widening from there: faster when the query is close to the
  // hint, as in ICP, where each point moves little between iterations.
  int NearestFrom(const Eigen::Vector3d& query, int hint, double max_dist_sq,
                  double* dist_sq) const;

  // The k nearest points, closest first (fewer when the tree holds fewer).
  // Only points with squared distance <= max_dist_sq are returned.
  void Knn(const Eigen::Vector3d& query, int k, std::vector<int>* indices,
           std::vector<double>* dist_sq,
           double max_dist_sq = std::numeric_limits<double>::infinity()) const;

  // The same answer as Knn, starting at the leaf of point `hint` as
  // NearestFrom does: faster when the query is near the hint (e.g. the
  // neighbours of a point of the tree itself, with hint = that point).
  void KnnFrom(const Eigen::Vector3d& query, int hint, int k, std::vector<int>* indices,
               std::vector<double>* dist_sq,
               double max_dist_sq = std::numeric_limits<double>::infinity()) const;

  // Every point within `radius` (inclusive), in no particular order unless
  // `sorted`. At most `max_results` when that is > 0 (then the closest ones,
  // sorted).
  void Radius(const Eigen::Vector3d& query, double radius, std::vector<int>* indices,
              std::vector<double>* dist_sq, bool sorted = false, int max_results = 0) const;

 private:
  friend class KdTreeSearch;  // the query routines (kdtree.cc)

  // Nodes are stored depth first: an inner node's left child follows it.
  struct Node {
    double split = 0;   // inner: the splitting coordinate
    int32_t dim = -1;   // -1 for a leaf, else the split dimension 0..2
    int32_t a = 0;      // leaf: begin into coords_; inner: the right child
    int32_t b = 0;      // leaf: end into coords_
    int32_t parent = -1;
  };
  struct BuildPoint;   // a point and its column, while building
  struct BuildOutput;  // nodes, cells and boxes of a (sub)tree being built
  static int32_t Build(BuildPoint* points, int32_t begin, int32_t end, int leaf_size,
                       int32_t parent, const double* cell, int threads, BuildOutput* out);

  size_t num_points_ = 0;        // finite points indexed
  std::vector<Node> nodes_;
  std::vector<int32_t> order_;   // tree order -> original column index
  std::vector<double> coords_;   // tree order, xyz interleaved
  std::vector<double> cells_;    // per node: its cell lo xyz, hi xyz (+-inf at the root)
  std::vector<double> boxes_;    // per node: the tight box of its points, lo xyz, hi xyz
  std::vector<int32_t> leaf_of_; // column index -> its leaf node (-1: not indexed)
  double lo_[3] = {0, 0, 0};     // bounding box of the finite points
  double hi_[3] = {0, 0, 0};
};

}  // namespace percept::cloud
