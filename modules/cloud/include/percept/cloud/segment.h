// Segmentation: RANSAC planes (ours, in the geometry module's RANSAC engine),
// Euclidean clusters, region growing on normals and curvature, min-cut
// foreground extraction (PCL), EM planes with parallel families, and the
// "TableTop" recipe (dominant plane, then
// Euclidean clusters of what lies above it, inside the table's outline; the
// table is the plane's inliers without the small pieces, under 2% of the
// largest, that lie apart from it).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {

// The plane n . p + d = 0 with |n| = 1, in the PointSet's local frame
// (positions relative to its origin).
struct Plane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double d = 0;
  double SignedDistance(const Eigen::Vector3d& p) const { return normal.dot(p) + d; }
};

// Least-squares plane through `indices` of `points` (all when empty): the
// normal is the eigenvector of the smallest eigenvalue of the scatter matrix
// and d = -n . centroid. FailedPrecondition for fewer than 3 points or
// collinear points. *rms (optional) receives the RMS point-plane distance.
StatusOr<Plane> FitPlane(const Eigen::Matrix3Xd& points, const std::vector<int>& indices = {},
                         double* rms = nullptr);

struct PlaneRansacOptions {
  double distance = 0.01;  // inlier threshold (metres, > 0)
  int max_iterations = 1000;
  double confidence = 0.999;
  uint64_t seed = 0;
  Status Check() const;
};

struct PlaneFit {
  Plane plane;            // refit by least squares on the inliers
  std::vector<int> inliers;  // indices into the PointSet
  double rms = 0;         // of the inliers
  size_t trials = 0;
};

// The plane with the most support among `candidates` (all points when
// empty). FailedPrecondition when fewer than 3 finite points are given or no
// plane is found.
StatusOr<PlaneFit> RansacPlane(const PointSet& points, const PlaneRansacOptions& options,
                               const std::vector<int>& candidates = {});

// Up to `max_planes` planes, each the largest RANSAC plane of what the
// previous ones left; stops when a plane would have fewer than `min_inliers`.
StatusOr<std::vector<PlaneFit>> ExtractPlanes(const PointSet& points,
                                              const PlaneRansacOptions& options, int max_planes,
                                              size_t min_inliers);

struct EmPlanesOptions {
  PlaneRansacOptions ransac;  // the initial planes (ExtractPlanes)
  int max_planes = 10;
  size_t min_inliers = 100;   // initial planes with fewer are not taken
  // Planes whose normals are within this angle (either sign) form a family
  // of parallel planes sharing one normal, the family's main direction.
  double parallel_deg = 5.0;
  // Point-plane noise (metres); 0 = half the RANSAC distance.
  double sigma = 0;
  int max_iterations = 50;
  double tolerance = 1e-7;  // stop when the mean log-likelihood changes less than this
  Status Check() const;
};

struct EmPlane {
  Plane plane;               // the family's normal, the plane's own offset
  int family = 0;            // index into EmPlanesResult::directions
  std::vector<int> points;   // the points it explains best (responsibility > 0.5), sorted
};

struct EmPlanesResult {
  std::vector<EmPlane> planes;             // in the order of the initial RANSAC planes
  std::vector<Eigen::Vector3d> directions;  // one unit normal per family
  int iterations = 0;
  double mean_log_likelihood = 0;  // per point, of the final mixture
  double sigma = 0;                // the point-plane noise used
};

// Planes by expectation-maximisation with hierarchical main directions
// (after Triebel, Burgard and Dellaert 2005): iterative RANSAC planes start a
// mixture of Gaussian point-plane distances plus a uniform outlier
// component over the bounding box; the planes are grouped into families of
// parallel planes, and each M-step refits every family's shared normal (the
// smallest eigenvector of its planes' summed weighted scatter) and every
// plane's offset. FailedPrecondition when no initial plane is found.
StatusOr<EmPlanesResult> EmPlanes(const PointSet& points, const EmPlanesOptions& options);

struct ClusterOptions {
  double tolerance = 0.02;  // points closer than this join a cluster (metres, > 0)
  size_t min_size = 100;    // smaller clusters are dropped
  size_t max_size = 0;      // larger ones too (0: no limit)
  Status Check() const;
};

// Connected components under the distance `tolerance` among `candidates`
// (all finite points when empty), largest first; each sorted by index.
StatusOr<std::vector<std::vector<int>>> EuclideanClusters(const PointSet& points,
                                                          const ClusterOptions& options,
                                                          const std::vector<int>& candidates = {});

struct RegionGrowingOptions {
  // Neighbours per point, for the surface variation and the growth (>= 3).
  int k = 30;
  // A neighbour joins the region when its normal is within this angle of the
  // current point's (normals taken as unoriented).
  double max_angle_deg = 3.0;
  // A joined point grows the region further only when its surface variation
  // (lambda0 / (l0 + l1 + l2) of its neighbourhood, PCL's "curvature") is
  // below this; points of higher variation (edges, corners) end a region.
  double max_curvature = 0.05;
  size_t min_size = 100;  // smaller regions are dropped
  size_t max_size = 0;    // larger ones too (0: no limit)
  int threads = 0;        // for the normals and curvature; 0 = all cores
  Status Check() const;
};

// Region growing on normals and curvature (Rabbani et al. 2006, the rule of
// PCL's RegionGrowing): seeds in order of increasing surface variation; each
// region takes the unassigned k nearest neighbours of its points whose normal
// is within max_angle_deg of that point's, and grows on from those below
// max_curvature. Uses the cloud's normals when it has them (else estimates
// them from the same k neighbours); points without a finite normal stay
// unassigned. Regions among `candidates` (all finite points when empty),
// largest first, each sorted by index.
StatusOr<std::vector<std::vector<int>>> RegionGrowing(const PointSet& points,
                                                      const RegionGrowingOptions& options,
                                                      const std::vector<int>& candidates = {});

struct MinCutOptions {
  Eigen::Vector3d seed = Eigen::Vector3d::Zero();  // a point on the object (world coordinates)
  // The background penalty grows with the distance from the seed measured
  // across this axis (horizontally, for a z-up scene).
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  // A little above the object's horizontal radius (metres, > 0): a point
  // costs distance / radius as foreground (and source_weight as background).
  double radius = 0.1;
  // Smoothness: neighbours at distance d are tied by exp(-(d / sigma)^2);
  // 0 = three times the median nearest-neighbour distance of the cloud.
  double sigma = 0;
  int k = 14;                 // neighbours per point in the graph (>= 2)
  double source_weight = 0.8;  // the cost of any point as background (PCL's source weight)
  Status Check() const;
};

struct MinCutResult {
  std::vector<int> foreground;  // point indices, sorted
  double max_flow = 0;          // the cut's cost
  double sigma = 0;             // the smoothness used
};

// Min-cut foreground/background segmentation from a seed point (Golovinsky
// & Funkhouser 2009) through PCL's MinCutSegmentation: a k-nearest-neighbour
// graph with smoothness edges; each point costs source_weight as background
// and (horizontal distance to the seed) / radius as foreground. Among
// `candidates` (all finite points when empty). FailedPrecondition with fewer
// than k + 1 points.
StatusOr<MinCutResult> MinCutSegment(const PointSet& points, const MinCutOptions& options,
                                     const std::vector<int>& candidates = {});

struct TableTopOptions {
  PlaneRansacOptions plane;  // the table
  ClusterOptions clusters;   // the objects on it
  // Object points lie between these heights above the plane (metres), on the
  // side of the plane facing the viewpoint.
  double min_height = 0.01;
  double max_height = 1.0;
  Eigen::Vector3d viewpoint = Eigen::Vector3d::Zero();  // world coordinates
  // Keep only points whose projection falls inside the table's convex
  // outline (PCL's polygonal prism), so that walls and floor beyond the
  // table are not taken for objects.
  bool inside_table_only = true;
  // Pieces of the plane's inliers apart by more than about this (metres:
  // their cells of this size on the plane do not touch) are separate pieces
  // (shadows of objects split a table into pieces closer than this); pieces
  // under 2% of the largest are not the table.
  double table_gap = 0.05;
  Status Check() const;
};

struct Segmentation {
  // Per point: 0 unassigned (background, outliers, too-small clusters),
  // 1 the table plane, 2.. the objects, largest first.
  Eigen::VectorXi labels;
  Plane table;
  size_t table_points = 0;
  std::vector<std::vector<int>> objects;  // point indices, objects[k] has label k + 2
};

StatusOr<Segmentation> TableTop(const PointSet& points, const TableTopOptions& options);

}  // namespace percept::cloud
