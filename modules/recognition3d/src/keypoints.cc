#include "percept/recognition3d/keypoints.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <unordered_map>
#include <vector>

#include "percept/cloud/kdtree.h"
#include "percept/cloud/normals.h"
#include "percept/core/parallel.h"
#include "percept/core/strings.h"
#include "pcl_keypoints.h"

namespace percept::recognition3d {
namespace {

bool Finite(const PointSet& cloud, Eigen::Index i) { return cloud.positions.col(i).allFinite(); }

// Cell key of a point on a grid of size `cell` anchored at the origin.
struct CellKey {
  int64_t x, y, z;
  bool operator==(const CellKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct CellHash {
  size_t operator()(const CellKey& k) const {
    return static_cast<size_t>(k.x * 73856093LL ^ k.y * 19349663LL ^ k.z * 83492791LL);
  }
};

std::vector<int> UniformKeypoints(const PointSet& cloud, double cell) {
  std::unordered_map<CellKey, std::pair<int, double>, CellHash> best;
  best.reserve(cloud.size() / 4 + 1);
  for (Eigen::Index i = 0; i < cloud.positions.cols(); ++i) {
    if (!Finite(cloud, i)) continue;
    const Eigen::Vector3d p = cloud.positions.col(i) / cell;
    const CellKey key{static_cast<int64_t>(std::floor(p.x())),
                      static_cast<int64_t>(std::floor(p.y())),
                      static_cast<int64_t>(std::floor(p.z()))};
    const Eigen::Vector3d centre(key.x + 0.5, key.y + 0.5, key.z + 0.5);
    const double d2 = (p - centre).squaredNorm();
    auto [it, inserted] = best.try_emplace(key, static_cast<int>(i), d2);
    if (!inserted && d2 < it->second.second) it->second = {static_cast<int>(i), d2};
  }
  std::vector<int> out;
  out.reserve(best.size());
  for (const auto& [key, v] : best) out.push_back(v.first);
  std::sort(out.begin(), out.end());
  return out;
}

StatusOr<std::vector<int>> IssKeypoints(const PointSet& cloud, const KeypointOptions& o) {
  const Eigen::Index n = cloud.positions.cols();
  const cloud::KdTree tree(cloud.positions, 12, o.threads);
  const double radius = o.radius;
  const double nms_radius = o.non_max_radius > 0 ? o.non_max_radius : o.radius;
  const int threads = ResolveThreads(o.threads, static_cast<size_t>(n));
  // Neighbour counts first: the weights of the weighted scatter matrix.
  std::vector<int> counts(static_cast<size_t>(n), 0);
  constexpr size_t kBlock = 512;
  const size_t blocks = (static_cast<size_t>(n) + kBlock - 1) / kBlock;
  std::vector<std::vector<int>> idx(static_cast<size_t>(threads));
  std::vector<std::vector<double>> d2(static_cast<size_t>(threads));
  PERCEPT_RETURN_IF_ERROR(ParallelFor(blocks, threads, [&](size_t b, int w) {
    for (size_t i = b * kBlock; i < std::min<size_t>(n, (b + 1) * kBlock); ++i) {
      const auto ii = static_cast<Eigen::Index>(i);
      if (!Finite(cloud, ii)) continue;
      tree.Radius(cloud.positions.col(ii), radius, &idx[w], &d2[w]);
      counts[i] = static_cast<int>(idx[w].size());
    }
    return Status::Ok();
  }));
  // Saliency (l3) of the candidates; -1 for the others.
  std::vector<double> saliency(static_cast<size_t>(n), -1.0);
  PERCEPT_RETURN_IF_ERROR(ParallelFor(blocks, threads, [&](size_t b, int w) {
    for (size_t i = b * kBlock; i < std::min<size_t>(n, (b + 1) * kBlock); ++i) {
      if (counts[i] < o.min_neighbors) continue;
      const auto ii = static_cast<Eigen::Index>(i);
      const Eigen::Vector3d p = cloud.positions.col(ii);
      tree.Radius(p, radius, &idx[w], &d2[w]);
      Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
      double weight_sum = 0;
      for (int j : idx[w]) {
        const double weight = 1.0 / std::max(1, counts[static_cast<size_t>(j)]);
        const Eigen::Vector3d d = cloud.positions.col(j) - p;
        scatter += weight * d * d.transpose();
        weight_sum += weight;
      }
      if (!(weight_sum > 0)) continue;
      scatter /= weight_sum;
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter, Eigen::EigenvaluesOnly);
      const double l3 = eig.eigenvalues()(0), l2 = eig.eigenvalues()(1),
                   l1 = eig.eigenvalues()(2);
      // l3 at rounding level (below 1e-9 l1) is a plane, not a salient point.
      if (!(l1 > 0) || !(l2 > 0) || !(l3 > 1e-9 * l1)) continue;
      if (l2 / l1 < o.gamma21 && l3 / l2 < o.gamma32) saliency[i] = l3;
    }
    return Status::Ok();
  }));
  std::vector<char> keep(static_cast<size_t>(n), 0);
  PERCEPT_RETURN_IF_ERROR(ParallelFor(blocks, threads, [&](size_t b, int w) {
    for (size_t i = b * kBlock; i < std::min<size_t>(n, (b + 1) * kBlock); ++i) {
      if (saliency[i] <= 0) continue;
      tree.Radius(cloud.positions.col(static_cast<Eigen::Index>(i)), nms_radius, &idx[w], &d2[w]);
      bool is_max = true;
      for (int j : idx[w]) {
        const double s = saliency[static_cast<size_t>(j)];
        // Ties go to the lower index, so exactly one of equal maxima stays.
        if (s > saliency[i] || (s == saliency[i] && static_cast<size_t>(j) < i)) {
          is_max = false;
          break;
        }
      }
      keep[i] = is_max;
    }
    return Status::Ok();
  }));
  std::vector<int> out;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (keep[static_cast<size_t>(i)]) out.push_back(static_cast<int>(i));
  }
  return out;
}

// Local surface patches (see keypoints.h): shape-index extrema.
StatusOr<std::vector<int>> LspKeypoints(const PointSet& cloud, const KeypointOptions& o) {
  if (!cloud.HasNormals()) {
    return InvalidArgument("keypoints: lsp needs normals (its shape index comes from the "
                           "principal curvatures)");
  }
  cloud::NormalOptions no;
  no.k = 30;
  no.radius = o.radius / 2;
  no.threads = o.threads;
  PERCEPT_ASSIGN_OR_RETURN(const cloud::Curvatures curv, cloud::PrincipalCurvatures(cloud, no));
  const Eigen::Index n = cloud.positions.cols();
  Eigen::VectorXd shape_index(n);
  std::vector<char> curved(static_cast<size_t>(n), 0);
  const double min_curvedness = 1.0 / (20.0 * o.radius);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double k1 = curv.k1(i), k2 = curv.k2(i);
    if (!std::isfinite(k1) || !std::isfinite(k2) || !Finite(cloud, i)) {
      shape_index(i) = std::numeric_limits<double>::quiet_NaN();
      continue;
    }
    // atan2 keeps the umbilic case (k1 == k2) defined: a cap, 0 or 1.
    shape_index(i) = 0.5 - std::atan2(k1 + k2, k1 - k2) / M_PI;
    curved[static_cast<size_t>(i)] = std::sqrt((k1 * k1 + k2 * k2) / 2) >= min_curvedness;
  }
  const double nms = o.non_max_radius > 0 ? o.non_max_radius : o.radius;
  const cloud::KdTree tree(cloud.positions, 12, o.threads);
  const int workers = ResolveThreads(o.threads, static_cast<size_t>(n));
  std::vector<std::vector<int>> idx(static_cast<size_t>(workers));
  std::vector<std::vector<double>> d2(static_cast<size_t>(workers));
  std::vector<char> keep(static_cast<size_t>(n), 0);
  PERCEPT_RETURN_IF_ERROR(ParallelFor(static_cast<size_t>(n), workers, [&](size_t i, int w) {
    if (!curved[i] || !std::isfinite(shape_index(static_cast<Eigen::Index>(i)))) {
      return Status::Ok();
    }
    tree.Radius(cloud.positions.col(static_cast<Eigen::Index>(i)), nms, &idx[w], &d2[w]);
    if (static_cast<int>(idx[w].size()) < o.min_neighbors) return Status::Ok();
    const double si = shape_index(static_cast<Eigen::Index>(i));
    double sum = 0;
    int count = 0;
    bool is_max = true, is_min = true;
    for (int j : idx[w]) {
      const double sj = shape_index(j);
      if (!std::isfinite(sj)) continue;
      sum += sj;
      ++count;
      if (j == static_cast<int>(i)) continue;
      // Ties go to the lower index, so that a flat run keeps one point.
      if (sj > si || (sj == si && j < static_cast<int>(i))) is_max = false;
      if (sj < si || (sj == si && j < static_cast<int>(i))) is_min = false;
    }
    const double mean = count > 0 ? sum / count : si;
    keep[i] = (is_max && si >= (1 + o.lsp_alpha) * mean) || (is_min && si <= (1 - o.lsp_beta) * mean);
    return Status::Ok();
  }));
  std::vector<int> out;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (keep[static_cast<size_t>(i)]) out.push_back(static_cast<int>(i));
  }
  return out;
}

}  // namespace

StatusOr<KeypointMethod> KeypointMethodFromName(const std::string& name) {
  if (name == "uniform") return KeypointMethod::kUniform;
  if (name == "iss") return KeypointMethod::kIss;
  if (name == "lsp") return KeypointMethod::kLsp;
  if (name == "harris") return KeypointMethod::kHarris;
  return InvalidArgument("unknown keypoint method '" + name +
                         "' (accepted: uniform, iss, lsp, harris)");
}

const char* KeypointMethodName(KeypointMethod method) {
  switch (method) {
    case KeypointMethod::kUniform: return "uniform";
    case KeypointMethod::kIss: return "iss";
    case KeypointMethod::kLsp: return "lsp";
    case KeypointMethod::kHarris: return "harris";
  }
  return "?";
}

Status KeypointOptions::Check() const {
  if (!(radius > 0) || !std::isfinite(radius)) {
    return InvalidArgument("keypoints: radius must be a finite value > 0 (metres), got " +
                           FormatNumber(radius));
  }
  if (!(non_max_radius >= 0) || !std::isfinite(non_max_radius)) {
    return InvalidArgument("keypoints: non_max_radius must be >= 0 (0 = radius), got " +
                           FormatNumber(non_max_radius));
  }
  if (!(gamma21 > 0 && gamma21 <= 1) || !(gamma32 > 0 && gamma32 <= 1)) {
    return InvalidArgument("keypoints: gamma21 and gamma32 must be in (0, 1], got " +
                           FormatNumber(gamma21) + " and " + FormatNumber(gamma32));
  }
  if (!(lsp_alpha >= 0 && lsp_alpha < 10) || !(lsp_beta >= 0 && lsp_beta <= 1)) {
    return InvalidArgument("keypoints: lsp_alpha must be in [0, 10) and lsp_beta in [0, 1], got " +
                           FormatNumber(lsp_alpha) + " and " + FormatNumber(lsp_beta));
  }
  if (!(harris_threshold >= 0) || !std::isfinite(harris_threshold)) {
    return InvalidArgument("keypoints: harris_threshold must be a finite value >= 0, got " +
                           FormatNumber(harris_threshold));
  }
  if (min_neighbors < 3) {
    return InvalidArgument("keypoints: min_neighbors must be >= 3, got " +
                           std::to_string(min_neighbors));
  }
  if (threads < 0) {
    return InvalidArgument("keypoints: threads must be >= 0 (0 = all cores), got " +
                           std::to_string(threads));
  }
  return Status::Ok();
}

StatusOr<std::vector<int>> DetectKeypoints(const PointSet& cloud, const KeypointOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  if (cloud.empty()) return std::vector<int>{};
  if (options.method == KeypointMethod::kUniform) return UniformKeypoints(cloud, options.radius);
  if (options.method == KeypointMethod::kLsp) return LspKeypoints(cloud, options);
  if (options.method == KeypointMethod::kHarris) {
    if (!cloud.HasNormals()) return InvalidArgument("keypoints: harris needs normals");
    // Finite points only (PCL's search would trip on the others).
    std::vector<int> finite;
    for (Eigen::Index i = 0; i < cloud.positions.cols(); ++i) {
      if (Finite(cloud, i) && cloud.normals.col(i).allFinite()) finite.push_back(static_cast<int>(i));
    }
    Eigen::Matrix3Xf points(3, static_cast<Eigen::Index>(finite.size()));
    Eigen::Matrix3Xf normals(3, points.cols());
    for (size_t k = 0; k < finite.size(); ++k) {
      points.col(static_cast<Eigen::Index>(k)) = cloud.positions.col(finite[k]).cast<float>();
      normals.col(static_cast<Eigen::Index>(k)) = cloud.normals.col(finite[k]);
    }
    PERCEPT_ASSIGN_OR_RETURN(std::vector<int> kp,
                             internal::HarrisKeypoints(points, normals, options.radius,
                                                       options.harris_threshold, options.threads));
    for (int& k : kp) k = finite[static_cast<size_t>(k)];
    return kp;
  }
  return IssKeypoints(cloud, options);
}

double SurfaceVariation(const Eigen::Matrix3Xd& points, const std::vector<int>& neighbours) {
  if (neighbours.size() < 3) return 0;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int j : neighbours) mean += points.col(j);
  mean /= static_cast<double>(neighbours.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (int j : neighbours) {
    const Eigen::Vector3d d = points.col(j) - mean;
    scatter += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter, Eigen::EigenvaluesOnly);
  const double sum = eig.eigenvalues().sum();
  return sum > 0 ? eig.eigenvalues()(0) / sum : 0.0;
}

StatusOr<std::vector<int>> DropFlatKeypoints(const PointSet& cloud, const std::vector<int>& keypoints,
                                             double radius, double min_variation, int threads) {
  if (!(radius > 0) || !(min_variation >= 0)) {
    return InvalidArgument("flat keypoints: radius must be > 0 and min_variation >= 0, got " +
                           FormatNumber(radius) + " and " + FormatNumber(min_variation));
  }
  if (min_variation == 0 || keypoints.empty()) return keypoints;
  const cloud::KdTree tree(cloud.positions, 12, threads);
  const int workers = ResolveThreads(threads, keypoints.size());
  std::vector<std::vector<int>> idx(static_cast<size_t>(workers));
  std::vector<std::vector<double>> d2(static_cast<size_t>(workers));
  std::vector<char> keep(keypoints.size(), 0);
  PERCEPT_RETURN_IF_ERROR(ParallelFor(keypoints.size(), workers, [&](size_t k, int w) {
    tree.Radius(cloud.positions.col(keypoints[k]), radius, &idx[w], &d2[w]);
    // min_variation > 0 here: a degenerate neighbourhood (variation 0) is dropped.
    keep[k] = SurfaceVariation(cloud.positions, idx[w]) >= min_variation;
    return Status::Ok();
  }));
  std::vector<int> out;
  for (size_t k = 0; k < keypoints.size(); ++k) {
    if (keep[k]) out.push_back(keypoints[k]);
  }
  return out;
}

Repeatability KeypointRepeatability(const PointSet& model, const std::vector<int>& model_keypoints,
                                    const PointSet& scene, const std::vector<int>& scene_keypoints,
                                    const Eigen::Matrix4d& scene_from_model, double epsilon) {
  Repeatability r;
  r.model_keypoints = model_keypoints.size();
  if (scene.empty() || model_keypoints.empty()) return r;
  const cloud::KdTree scene_tree(scene.positions);
  Eigen::Matrix3Xd scene_kp(3, static_cast<Eigen::Index>(scene_keypoints.size()));
  for (size_t i = 0; i < scene_keypoints.size(); ++i) {
    scene_kp.col(static_cast<Eigen::Index>(i)) = scene.positions.col(scene_keypoints[i]);
  }
  const cloud::KdTree kp_tree(scene_kp);
  const double eps2 = epsilon * epsilon;
  const Eigen::Matrix3d rot = scene_from_model.topLeftCorner<3, 3>();
  // Both clouds' local origins are folded into the translation.
  const Eigen::Vector3d t =
      scene_from_model.topRightCorner<3, 1>() + rot * model.origin - scene.origin;
  for (int k : model_keypoints) {
    const Eigen::Vector3d p = rot * model.positions.col(k) + t;
    double d2 = 0;
    if (scene_tree.Nearest(p, eps2, &d2) < 0) continue;
    ++r.visible;
    if (!kp_tree.empty() && kp_tree.Nearest(p, eps2, &d2) >= 0) ++r.repeated;
  }
  r.rate = r.visible ? static_cast<double>(r.repeated) / static_cast<double>(r.visible) : 0.0;
  return r;
}

}  // namespace percept::recognition3d
