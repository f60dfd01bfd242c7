#include "percept/cloud/segment.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>
#include <unordered_map>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "percept/cloud/kdtree.h"
#include "percept/cloud/normals.h"
#include "segment_internal.h"
#include "percept/geometry/ransac.h"

namespace percept::cloud {
namespace {

// Pieces of the table plane with fewer points than this fraction of the
// largest piece are not part of the table.
constexpr double kMinTablePiece = 0.02;

std::string Num(double v) {
  std::string s = std::to_string(v);
  s.erase(s.find_last_not_of('0') + 1);
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s;
}

// RANSAC estimator over points[idx[k]]: 3-point planes, refit by least squares.
struct PlaneEstimator {
  using Model = Plane;
  static constexpr int kMinSampleSize = 3;
  const Eigen::Matrix3Xd& points;
  const std::vector<int>& idx;

  size_t NumData() const { return idx.size(); }
  Eigen::Vector3d P(size_t k) const { return points.col(idx[k]); }

  std::vector<Plane> Estimate(const std::vector<size_t>& s) const {
    const Eigen::Vector3d a = P(s[0]), b = P(s[1]), c = P(s[2]);
    Eigen::Vector3d n = (b - a).cross(c - a);
    const double len = n.norm();
    if (!(len > 1e-12 * std::max(1.0, (b - a).squaredNorm()))) return {};
    n /= len;
    return {Plane{n, -n.dot(a)}};
  }
  void SquaredResiduals(const Plane& m, std::vector<double>* out) const {
    out->resize(idx.size());
    for (size_t k = 0; k < idx.size(); ++k) {
      const double r = m.SignedDistance(P(k));
      (*out)[k] = r * r;
    }
  }
  bool Refit(const std::vector<size_t>& inliers, Plane* m) const {
    std::vector<int> sub(inliers.size());
    for (size_t k = 0; k < inliers.size(); ++k) sub[k] = idx[inliers[k]];
    StatusOr<Plane> p = FitPlane(points, sub);
    if (!p.ok()) return false;
    *m = *p;
    return true;
  }
};

// Convex hull (Andrew's monotone chain) of 2D points, counter-clockwise.
std::vector<Eigen::Vector2d> ConvexHull(std::vector<Eigen::Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  if (p.size() < 3) return p;
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
  };
  std::vector<Eigen::Vector2d> h(2 * p.size());
  size_t k = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(h[k - 2], h[k - 1], p[i]) <= 0) --k;
    h[k++] = p[i];
  }
  for (size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}

bool InsideConvex(const std::vector<Eigen::Vector2d>& hull, const Eigen::Vector2d& q) {
  if (hull.size() < 3) return false;
  for (size_t i = 0; i < hull.size(); ++i) {
    const Eigen::Vector2d& a = hull[i];
    const Eigen::Vector2d& b = hull[(i + 1) % hull.size()];
    if ((b.x() - a.x()) * (q.y() - a.y()) - (b.y() - a.y()) * (q.x() - a.x()) < 0) return false;
  }
  return true;
}

// Connected pieces of `indices` (points near `plane`) on a grid of cells of
// edge `gap` in the plane's coordinates, 8-connected: points in cells that do
// not touch are apart by more than `gap`. Returns the points of the pieces
// holding at least kMinTablePiece of the largest piece's points. O(n).
std::vector<int> LargePieces(const PointSet& points, const std::vector<int>& indices,
                             const Plane& plane, double gap) {
  const Eigen::Vector3d u = plane.normal.unitOrthogonal(), v = plane.normal.cross(u);
  std::unordered_map<uint64_t, int> cell_of;  // packed cell -> cell index
  std::vector<std::pair<int64_t, int64_t>> cells;
  std::vector<int> point_cell(indices.size());
  for (size_t k = 0; k < indices.size(); ++k) {
    const Eigen::Vector3d p = points.positions.col(indices[k]);
    const int64_t a = static_cast<int64_t>(std::floor(u.dot(p) / gap));
    const int64_t b = static_cast<int64_t>(std::floor(v.dot(p) / gap));
    const uint64_t key = (static_cast<uint64_t>(a) << 32) ^ static_cast<uint64_t>(b & 0xffffffff);
    auto [it, inserted] = cell_of.emplace(key, static_cast<int>(cells.size()));
    if (inserted) cells.emplace_back(a, b);
    point_cell[k] = it->second;
  }
  // Flood fill over the occupied cells.
  std::vector<int> piece(cells.size(), -1);
  std::vector<size_t> piece_points;
  std::vector<size_t> count(cells.size(), 0);
  for (int c : point_cell) ++count[static_cast<size_t>(c)];
  std::vector<int> stack;
  for (size_t c0 = 0; c0 < cells.size(); ++c0) {
    if (piece[c0] >= 0) continue;
    const int id = static_cast<int>(piece_points.size());
    piece_points.push_back(0);
    piece[c0] = id;
    stack.assign(1, static_cast<int>(c0));
    while (!stack.empty()) {
      const int c = stack.back();
      stack.pop_back();
      piece_points[static_cast<size_t>(id)] += count[static_cast<size_t>(c)];
      const auto [a, b] = cells[static_cast<size_t>(c)];
      for (int64_t da = -1; da <= 1; ++da) {
        for (int64_t db = -1; db <= 1; ++db) {
          const int64_t na = a + da, nb = b + db;
          const uint64_t key = (static_cast<uint64_t>(na) << 32) ^ static_cast<uint64_t>(nb & 0xffffffff);
          auto it = cell_of.find(key);
          if (it == cell_of.end() || piece[static_cast<size_t>(it->second)] >= 0) continue;
          piece[static_cast<size_t>(it->second)] = id;
          stack.push_back(it->second);
        }
      }
    }
  }
  if (piece_points.empty()) return {};
  const size_t largest = *std::max_element(piece_points.begin(), piece_points.end());
  std::vector<int> kept;
  kept.reserve(indices.size());
  for (size_t k = 0; k < indices.size(); ++k) {
    const size_t n = piece_points[static_cast<size_t>(piece[static_cast<size_t>(point_cell[k])])];
    if (static_cast<double>(n) >= kMinTablePiece * static_cast<double>(largest)) kept.push_back(indices[k]);
  }
  return kept;
}

}  // namespace

namespace internal {

std::vector<int> FiniteIndices(const PointSet& points, const std::vector<int>& candidates) {
  std::vector<int> out;
  auto finite = [&](int i) { return points.positions.col(i).allFinite(); };
  if (candidates.empty()) {
    out.reserve(points.size());
    for (int i = 0; i < static_cast<int>(points.size()); ++i) {
      if (finite(i)) out.push_back(i);
    }
  } else {
    for (int i : candidates) {
      if (i >= 0 && static_cast<size_t>(i) < points.size() && finite(i)) out.push_back(i);
    }
  }
  return out;
}

}  // namespace internal

using internal::FiniteIndices;

StatusOr<Plane> FitPlane(const Eigen::Matrix3Xd& points, const std::vector<int>& indices,
                         double* rms) {
  const size_t n = indices.empty() ? static_cast<size_t>(points.cols()) : indices.size();
  if (n < 3) {
    return FailedPrecondition("plane fit: needs at least 3 points, got " + std::to_string(n));
  }
  auto at = [&](size_t k) -> Eigen::Vector3d {
    return points.col(indices.empty() ? static_cast<Eigen::Index>(k) : indices[k]);
  };
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < n; ++k) centroid += at(k);
  centroid /= static_cast<double>(n);
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d q = at(k) - centroid;
    scatter += q * q.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  const Eigen::Vector3d ev = eig.eigenvalues();  // ascending
  if (!(ev(1) > 1e-12 * std::max(1e-300, ev(2))) || !scatter.allFinite()) {
    return FailedPrecondition("plane fit: the " + std::to_string(n) +
                              " points are collinear or coincide");
  }
  Plane plane;
  plane.normal = eig.eigenvectors().col(0).normalized();
  plane.d = -plane.normal.dot(centroid);
  if (rms != nullptr) {
    double sum2 = 0;
    for (size_t k = 0; k < n; ++k) {
      const double r = plane.SignedDistance(at(k));
      sum2 += r * r;
    }
    *rms = std::sqrt(sum2 / static_cast<double>(n));
  }
  return plane;
}

Status PlaneRansacOptions::Check() const {
  if (!(distance > 0) || !std::isfinite(distance)) {
    return InvalidArgument("plane distance: expected a finite number > 0, got " + Num(distance));
  }
  if (max_iterations < 1) {
    return InvalidArgument("plane max_iterations: expected an integer >= 1, got " +
                           std::to_string(max_iterations));
  }
  if (!(confidence > 0 && confidence <= 1)) {
    return InvalidArgument("plane confidence: expected a number in (0, 1], got " + Num(confidence));
  }
  return Status::Ok();
}

StatusOr<PlaneFit> RansacPlane(const PointSet& points, const PlaneRansacOptions& options,
                               const std::vector<int>& candidates) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  const std::vector<int> idx = FiniteIndices(points, candidates);
  if (idx.size() < 3) {
    return FailedPrecondition("plane RANSAC: needs at least 3 finite points, got " +
                              std::to_string(idx.size()));
  }
  geometry::RansacOptions ro;
  ro.max_error = options.distance;
  ro.max_iterations = options.max_iterations;
  ro.confidence = options.confidence;
  ro.seed = options.seed;
  PERCEPT_RETURN_IF_ERROR(ro.Check());
  const auto r = geometry::RunRansac(PlaneEstimator{points.positions, idx}, ro);
  if (!r.report.success) return FailedPrecondition("plane RANSAC: no plane found");
  PlaneFit fit;
  fit.trials = r.report.num_trials;
  for (size_t k = 0; k < idx.size(); ++k) {
    if (r.report.inlier_mask[k]) fit.inliers.push_back(idx[k]);
  }
  StatusOr<Plane> refit = FitPlane(points.positions, fit.inliers, &fit.rms);
  fit.plane = refit.ok() ? *refit : r.model;
  // Inliers of the refit plane, so that they agree with fit.plane.
  fit.inliers.clear();
  double sum2 = 0;
  for (int i : idx) {
    const double dist = fit.plane.SignedDistance(points.positions.col(i));
    if (std::abs(dist) <= options.distance) {
      fit.inliers.push_back(i);
      sum2 += dist * dist;
    }
  }
  fit.rms = fit.inliers.empty() ? 0 : std::sqrt(sum2 / static_cast<double>(fit.inliers.size()));
  return fit;
}

StatusOr<std::vector<PlaneFit>> ExtractPlanes(const PointSet& points,
                                              const PlaneRansacOptions& options, int max_planes,
                                              size_t min_inliers) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  std::vector<PlaneFit> planes;
  std::vector<int> remaining = FiniteIndices(points, {});
  PlaneRansacOptions o = options;
  while (static_cast<int>(planes.size()) < max_planes && remaining.size() >= std::max<size_t>(3, min_inliers)) {
    StatusOr<PlaneFit> fit = RansacPlane(points, o, remaining);
    if (!fit.ok() || fit->inliers.size() < min_inliers) break;
    // Only the remaining points may be taken (the refit may reach others).
    std::vector<char> taken(points.size(), 0);
    std::vector<int> inliers;
    std::vector<char> in_remaining(points.size(), 0);
    for (int i : remaining) in_remaining[static_cast<size_t>(i)] = 1;
    for (int i : fit->inliers) {
      if (in_remaining[static_cast<size_t>(i)]) {
        taken[static_cast<size_t>(i)] = 1;
        inliers.push_back(i);
      }
    }
    fit->inliers = std::move(inliers);
    std::vector<int> rest;
    for (int i : remaining) {
      if (!taken[static_cast<size_t>(i)]) rest.push_back(i);
    }
    remaining = std::move(rest);
    planes.push_back(std::move(*fit));
    ++o.seed;
  }
  return planes;
}

Status ClusterOptions::Check() const {
  if (!(tolerance > 0) || !std::isfinite(tolerance)) {
    return InvalidArgument("cluster tolerance: expected a finite number > 0, got " + Num(tolerance));
  }
  if (max_size != 0 && max_size < min_size) {
    return InvalidArgument("cluster max_size (" + std::to_string(max_size) +
                           ") is below min_size (" + std::to_string(min_size) + ")");
  }
  return Status::Ok();
}

StatusOr<std::vector<std::vector<int>>> EuclideanClusters(const PointSet& points,
                                                          const ClusterOptions& options,
                                                          const std::vector<int>& candidates) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  const std::vector<int> idx = FiniteIndices(points, candidates);
  Eigen::Matrix3Xd sub(3, static_cast<Eigen::Index>(idx.size()));
  for (size_t k = 0; k < idx.size(); ++k) sub.col(static_cast<Eigen::Index>(k)) = points.positions.col(idx[k]);
  const KdTree tree(sub);
  std::vector<char> seen(idx.size(), 0);
  std::vector<std::vector<int>> clusters;
  std::vector<int> queue, nn;
  std::vector<double> d2;
  for (size_t seed = 0; seed < idx.size(); ++seed) {
    if (seen[seed]) continue;
    seen[seed] = 1;
    queue.assign(1, static_cast<int>(seed));
    for (size_t q = 0; q < queue.size(); ++q) {
      tree.Radius(sub.col(queue[q]), options.tolerance, &nn, &d2);
      for (int j : nn) {
        if (!seen[static_cast<size_t>(j)]) {
          seen[static_cast<size_t>(j)] = 1;
          queue.push_back(j);
        }
      }
    }
    if (queue.size() < options.min_size) continue;
    if (options.max_size != 0 && queue.size() > options.max_size) continue;
    std::vector<int> cluster(queue.size());
    for (size_t k = 0; k < queue.size(); ++k) cluster[k] = idx[static_cast<size_t>(queue[k])];
    std::sort(cluster.begin(), cluster.end());
    clusters.push_back(std::move(cluster));
  }
  std::stable_sort(clusters.begin(), clusters.end(),
                   [](const std::vector<int>& a, const std::vector<int>& b) { return a.size() > b.size(); });
  return clusters;
}

Status RegionGrowingOptions::Check() const {
  if (k < 3) return InvalidArgument("region growing k: expected at least 3 neighbours, got " + std::to_string(k));
  if (!(max_angle_deg > 0 && max_angle_deg < 90)) {
    return InvalidArgument("region growing max_angle_deg: expected a number in (0, 90), got " +
                           Num(max_angle_deg));
  }
  if (!(max_curvature > 0) || !std::isfinite(max_curvature)) {
    return InvalidArgument("region growing max_curvature: expected a finite number > 0, got " +
                           Num(max_curvature));
  }
  if (max_size != 0 && max_size < min_size) {
    return InvalidArgument("region growing max_size (" + std::to_string(max_size) +
                           ") is below min_size (" + std::to_string(min_size) + ")");
  }
  return Status::Ok();
}

StatusOr<std::vector<std::vector<int>>> RegionGrowing(const PointSet& points,
                                                      const RegionGrowingOptions& options,
                                                      const std::vector<int>& candidates) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  // Normals (the cloud's, or estimated) and the surface variation, from the
  // same k neighbours.
  PointSet estimated;
  estimated.positions = points.positions;
  estimated.origin = points.origin;
  NormalOptions no;
  no.k = options.k;
  no.threads = options.threads;
  Eigen::VectorXf variation;
  PERCEPT_RETURN_IF_ERROR(EstimateNormals(&estimated, no, &variation));
  const Eigen::Matrix3Xf& normals = points.HasNormals() ? points.normals : estimated.normals;

  std::vector<int> idx;
  for (int i : FiniteIndices(points, candidates)) {
    if (normals.col(i).allFinite() && std::isfinite(variation(i))) idx.push_back(i);
  }
  Eigen::Matrix3Xd sub(3, static_cast<Eigen::Index>(idx.size()));
  for (size_t j = 0; j < idx.size(); ++j) sub.col(static_cast<Eigen::Index>(j)) = points.positions.col(idx[j]);
  const KdTree tree(sub);
  std::vector<int> seeds(idx.size());
  std::iota(seeds.begin(), seeds.end(), 0);
  std::stable_sort(seeds.begin(), seeds.end(),
                   [&](int a, int b) { return variation(idx[static_cast<size_t>(a)]) < variation(idx[static_cast<size_t>(b)]); });
  const double cos_max = std::cos(options.max_angle_deg * M_PI / 180.0);
  std::vector<char> assigned(idx.size(), 0);
  std::vector<std::vector<int>> regions;
  std::vector<int> region, queue, nn;
  std::vector<double> d2;
  for (int seed : seeds) {
    if (assigned[static_cast<size_t>(seed)]) continue;
    assigned[static_cast<size_t>(seed)] = 1;
    region.assign(1, seed);
    queue.assign(1, seed);
    for (size_t q = 0; q < queue.size(); ++q) {
      const int cur = queue[q];
      const Eigen::Vector3f n = normals.col(idx[static_cast<size_t>(cur)]);
      tree.Knn(sub.col(cur), options.k, &nn, &d2);
      for (int j : nn) {
        if (assigned[static_cast<size_t>(j)]) continue;
        const int pj = idx[static_cast<size_t>(j)];
        if (std::abs(n.dot(normals.col(pj))) < cos_max) continue;
        assigned[static_cast<size_t>(j)] = 1;
        region.push_back(j);
        if (variation(pj) < options.max_curvature) queue.push_back(j);
      }
    }
    if (region.size() < options.min_size) continue;
    if (options.max_size != 0 && region.size() > options.max_size) continue;
    std::vector<int> out(region.size());
    for (size_t j = 0; j < region.size(); ++j) out[j] = idx[static_cast<size_t>(region[j])];
    std::sort(out.begin(), out.end());
    regions.push_back(std::move(out));
  }
  std::stable_sort(regions.begin(), regions.end(),
                   [](const std::vector<int>& a, const std::vector<int>& b) { return a.size() > b.size(); });
  return regions;
}

Status TableTopOptions::Check() const {
  PERCEPT_RETURN_IF_ERROR(plane.Check());
  PERCEPT_RETURN_IF_ERROR(clusters.Check());
  if (!(min_height >= 0) || !(max_height > min_height) || !std::isfinite(max_height)) {
    return InvalidArgument("table top heights: expected 0 <= min_height < max_height, got " +
                           Num(min_height) + " and " + Num(max_height));
  }
  if (!viewpoint.allFinite()) return InvalidArgument("table top viewpoint: not finite");
  if (!(table_gap > 0) || !std::isfinite(table_gap)) {
    return InvalidArgument("table top table_gap: expected a finite number > 0, got " + Num(table_gap));
  }
  return Status::Ok();
}

StatusOr<Segmentation> TableTop(const PointSet& points, const TableTopOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  PERCEPT_ASSIGN_OR_RETURN(PlaneFit table, RansacPlane(points, options.plane));
  Segmentation seg;
  seg.table = table.plane;
  // The normal faces the viewpoint: objects stand on that side.
  const Eigen::Vector3d view = options.viewpoint - points.origin;
  if (seg.table.SignedDistance(view) < 0) {
    seg.table.normal = -seg.table.normal;
    seg.table.d = -seg.table.d;
  }
  // The table is made of the large connected pieces of the plane's inliers:
  // small ones (the foot of a wall, a strip of floor in the same plane) would
  // stretch its outline.
  table.inliers = LargePieces(points, table.inliers, table.plane, options.table_gap);
  seg.labels = Eigen::VectorXi::Zero(static_cast<Eigen::Index>(points.size()));
  for (int i : table.inliers) seg.labels(i) = 1;
  seg.table_points = table.inliers.size();

  // The table's outline in plane coordinates.
  const Eigen::Vector3d n = seg.table.normal;
  const Eigen::Vector3d u = n.unitOrthogonal(), v = n.cross(u);
  auto in_plane = [&](const Eigen::Vector3d& p) { return Eigen::Vector2d(u.dot(p), v.dot(p)); };
  std::vector<Eigen::Vector2d> hull;
  if (options.inside_table_only) {
    std::vector<Eigen::Vector2d> projected;
    projected.reserve(table.inliers.size());
    for (int i : table.inliers) projected.push_back(in_plane(points.positions.col(i)));
    hull = ConvexHull(std::move(projected));
  }
  std::vector<int> above;
  for (int i = 0; i < static_cast<int>(points.size()); ++i) {
    if (seg.labels(i) != 0 || !points.positions.col(i).allFinite()) continue;
    const Eigen::Vector3d p = points.positions.col(i);
    const double h = seg.table.SignedDistance(p);
    if (h < options.min_height || h > options.max_height) continue;
    if (options.inside_table_only && !InsideConvex(hull, in_plane(p))) continue;
    above.push_back(i);
  }
  if (!above.empty()) {
    PERCEPT_ASSIGN_OR_RETURN(seg.objects, EuclideanClusters(points, options.clusters, above));
  }
  for (size_t k = 0; k < seg.objects.size(); ++k) {
    for (int i : seg.objects[k]) seg.labels(i) = static_cast<int>(k) + 2;
  }
  return seg;
}

}  // namespace percept::cloud
