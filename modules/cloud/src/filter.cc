#include "percept/cloud/filter.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>
#include <unordered_map>
#include <vector>

#include "percept/cloud/kdtree.h"
#include "percept/core/parallel.h"

namespace percept::cloud {
namespace {

bool FiniteColumn(const Eigen::Matrix3Xd& m, Eigen::Index i) {
  return std::isfinite(m(0, i)) && std::isfinite(m(1, i)) && std::isfinite(m(2, i));
}

std::string Num(double v) {
  std::string s = std::to_string(v);
  s.erase(s.find_last_not_of('0') + 1);
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s;
}

Status CheckPositive(const char* name, double v) {
  if (!(v > 0) || !std::isfinite(v)) {
    return InvalidArgument(std::string(name) + ": expected a finite number > 0, got " + Num(v));
  }
  return Status::Ok();
}

// Per-point neighbour statistics for the outlier filters, in parallel.
// fn(i, tree) -> value for point i.
template <typename Fn>
StatusOr<std::vector<double>> PerPoint(const PointSet& points, int threads, Fn fn) {
  const KdTree tree(points.positions);
  std::vector<double> values(points.size(), 0.0);
  PERCEPT_RETURN_IF_ERROR(ParallelFor(points.size(), ResolveThreads(threads, points.size()),
                                      [&](size_t i, int) {
                                        values[i] = fn(i, tree);
                                        return Status::Ok();
                                      }));
  return values;
}

}  // namespace

PointSet RemoveNonFinite(const PointSet& points) {
  std::vector<bool> keep(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const auto c = static_cast<Eigen::Index>(i);
    bool ok = FiniteColumn(points.positions, c);
    if (ok && points.HasNormals()) ok = points.normals.col(c).allFinite();
    keep[i] = ok;
  }
  return points.Select(keep);
}

StatusOr<PointSet> VoxelDownsample(const PointSet& points, double voxel) {
  PERCEPT_RETURN_IF_ERROR(CheckPositive("voxel", voxel));
  PERCEPT_RETURN_IF_ERROR(points.Check());
  // Voxel keys packed into 64 bits: 21 bits per axis, which covers
  // 2^21 voxels of extent per axis; beyond that the key wraps and distinct
  // voxels may merge, so refuse (a 1 cm grid spans 20 km).
  constexpr int64_t kRange = int64_t{1} << 20;
  const double inv = 1.0 / voxel;
  std::unordered_map<uint64_t, uint32_t> slot;
  slot.reserve(points.size() / 4 + 16);
  std::vector<uint32_t> voxel_of(points.size(), UINT32_MAX);
  uint32_t next = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const auto c = static_cast<Eigen::Index>(i);
    if (!FiniteColumn(points.positions, c)) continue;
    int64_t k[3];
    for (int d = 0; d < 3; ++d) {
      const double f = std::floor(points.positions(d, c) * inv);
      if (f < -kRange || f >= kRange) {
        return InvalidArgument("voxel: " + Num(voxel) + " m is too fine for a cloud spanning " +
                               Num(std::abs(points.positions(d, c))) +
                               " m from its origin (at most 2^20 voxels per axis and side)");
      }
      k[d] = static_cast<int64_t>(f) + kRange;
    }
    const uint64_t key = (static_cast<uint64_t>(k[0]) << 42) | (static_cast<uint64_t>(k[1]) << 21) |
                         static_cast<uint64_t>(k[2]);
    auto [it, inserted] = slot.emplace(key, next);
    if (inserted) ++next;
    voxel_of[i] = it->second;
  }

  const Eigen::Index m = next;
  PointSet out;
  out.origin = points.origin;
  Eigen::Matrix3Xd sum = Eigen::Matrix3Xd::Zero(3, m);
  Eigen::VectorXd count = Eigen::VectorXd::Zero(m);
  Eigen::Matrix3Xf nsum;
  Eigen::Matrix3Xd csum;
  Eigen::VectorXd isum;
  if (points.HasNormals()) nsum = Eigen::Matrix3Xf::Zero(3, m);
  if (points.HasColors()) csum = Eigen::Matrix3Xd::Zero(3, m);
  if (points.HasIntensities()) isum = Eigen::VectorXd::Zero(m);
  std::vector<std::unordered_map<int, int>> label_votes(points.HasLabels() ? m : 0);
  for (size_t i = 0; i < points.size(); ++i) {
    const uint32_t v = voxel_of[i];
    if (v == UINT32_MAX) continue;
    const auto c = static_cast<Eigen::Index>(i);
    sum.col(v) += points.positions.col(c);
    count(v) += 1;
    if (points.HasNormals() && points.normals.col(c).allFinite()) {
      // Normals may be flipped relative to each other: align to the first.
      Eigen::Vector3f n = points.normals.col(c);
      if (nsum.col(v).dot(n) < 0) n = -n;
      nsum.col(v) += n;
    }
    if (points.HasColors()) csum.col(v) += points.colors.col(c).cast<double>();
    if (points.HasIntensities()) isum(v) += points.intensities(c);
    if (points.HasLabels()) ++label_votes[v][points.labels(c)];
  }
  out.positions = sum.array().rowwise() / count.transpose().array();
  if (points.HasNormals()) {
    out.normals.resize(3, m);
    for (Eigen::Index v = 0; v < m; ++v) {
      const float len = nsum.col(v).norm();
      out.normals.col(v) = len > 0 ? Eigen::Vector3f(nsum.col(v) / len)
                                   : Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
    }
  }
  if (points.HasColors()) {
    out.colors = (csum.array().rowwise() / count.transpose().array()).round().cast<uint8_t>();
  }
  if (points.HasIntensities()) out.intensities = (isum.array() / count.array()).cast<float>();
  if (points.HasLabels()) {
    out.labels.resize(m);
    for (Eigen::Index v = 0; v < m; ++v) {
      int best = 0, votes = -1;
      for (const auto& [label, n] : label_votes[static_cast<size_t>(v)]) {
        if (n > votes || (n == votes && label < best)) best = label, votes = n;
      }
      out.labels(v) = best;
    }
  }
  return out;
}

StatusOr<PointSet> StatisticalOutlierRemoval(const PointSet& points, int k, double std_ratio,
                                             int threads) {
  if (k < 1) return InvalidArgument("k: expected an integer >= 1, got " + std::to_string(k));
  if (!(std_ratio >= 0) || !std::isfinite(std_ratio)) {
    return InvalidArgument("std_ratio: expected a finite number >= 0, got " + Num(std_ratio));
  }
  if (points.size() <= static_cast<size_t>(k)) return points;  // too few to judge
  PERCEPT_ASSIGN_OR_RETURN(
      std::vector<double> mean_dist,
      PerPoint(points, threads, [&](size_t i, const KdTree& tree) {
        std::vector<int> idx;
        std::vector<double> d2;
        // k + 1: the point itself is its own nearest neighbour.
        tree.Knn(points.positions.col(static_cast<Eigen::Index>(i)), k + 1, &idx, &d2);
        double s = 0;
        int n = 0;
        for (size_t j = 0; j < idx.size(); ++j) {
          if (static_cast<size_t>(idx[j]) == i) continue;
          s += std::sqrt(d2[j]);
          if (++n == k) break;
        }
        return n > 0 ? s / n : std::numeric_limits<double>::infinity();
      }));
  double sum = 0, sum2 = 0;
  size_t n = 0;
  for (double d : mean_dist) {
    if (!std::isfinite(d)) continue;
    sum += d;
    sum2 += d * d;
    ++n;
  }
  const double mean = n > 0 ? sum / static_cast<double>(n) : 0;
  const double var = n > 1 ? std::max(0.0, (sum2 - sum * mean) / static_cast<double>(n - 1)) : 0;
  const double limit = mean + std_ratio * std::sqrt(var);
  std::vector<bool> keep(points.size());
  for (size_t i = 0; i < points.size(); ++i) keep[i] = mean_dist[i] <= limit;
  return points.Select(keep);
}

StatusOr<PointSet> RadiusOutlierRemoval(const PointSet& points, double radius, int min_neighbors,
                                        int threads) {
  PERCEPT_RETURN_IF_ERROR(CheckPositive("radius", radius));
  if (min_neighbors < 0) {
    return InvalidArgument("min_neighbors: expected an integer >= 0, got " +
                           std::to_string(min_neighbors));
  }
  PERCEPT_ASSIGN_OR_RETURN(
      std::vector<double> neighbours,
      PerPoint(points, threads, [&](size_t i, const KdTree& tree) {
        std::vector<int> idx;
        std::vector<double> d2;
        // The point itself is found too: ask for one more.
        tree.Radius(points.positions.col(static_cast<Eigen::Index>(i)), radius, &idx, &d2,
                    false, min_neighbors + 1);
        return static_cast<double>(idx.size()) - 1.0;
      }));
  std::vector<bool> keep(points.size());
  for (size_t i = 0; i < points.size(); ++i) keep[i] = neighbours[i] >= min_neighbors;
  return points.Select(keep);
}

StatusOr<PointSet> CropBox(const PointSet& points, const Eigen::Vector3d& min,
                           const Eigen::Vector3d& max, bool invert) {
  if (!min.allFinite() || !max.allFinite() || (min.array() > max.array()).any()) {
    return InvalidArgument("crop box: expected finite min <= max on every axis, got min (" +
                           Num(min.x()) + ", " + Num(min.y()) + ", " + Num(min.z()) + ") max (" +
                           Num(max.x()) + ", " + Num(max.y()) + ", " + Num(max.z()) + ")");
  }
  const Eigen::Vector3d lo = min - points.origin, hi = max - points.origin;
  std::vector<bool> keep(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const auto p = points.positions.col(static_cast<Eigen::Index>(i));
    const bool inside = (p.array() >= lo.array()).all() && (p.array() <= hi.array()).all();
    keep[i] = inside != invert;
  }
  return points.Select(keep);
}

}  // namespace percept::cloud
