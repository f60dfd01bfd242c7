// Our ensemble of shape functions (after Wohlkinger & Vincze 2011): PCL's
// ESFEstimation seeds the C library's rand() from the clock, so its
// histograms change from run to run and race between threads. Ours samples
// with a seeded generator: the same cloud gives the same histogram.
//
// The cloud is centred on its centroid, scaled so that its farthest point
// lies on the sphere inscribed in a 64^3 voxel grid, and voxelised (a voxel
// is on the surface when a point falls in it). kSamples random point
// triples each give
//   - per pair, its distance (D2) and the voxels its segment crosses between
//     the two end voxels: all on the surface (in), none (out) or some (mixed,
//     whose on-surface fraction is also binned: the ratio histogram);
//   - per corner, its angle (A3), classed by the opposite side's line;
//   - the square root of the triangle's area (D3), in when all three lines
//     are in, out when all are out, else mixed.
// Ten histograms of 64 bins: D2 in / out / mixed, the mixed ratio, A3 in /
// out / mixed, D3 in / out / mixed; each bin divided by kSamples.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "esf.h"

namespace percept::recognition3d::internal {
namespace {

constexpr int kGrid = 64;
constexpr int kBins = 64;
constexpr int kSamples = 20000;
constexpr uint64_t kSeed = 0x45534621;  // "ESF!"

enum LineClass { kIn = 0, kOut = 1, kMixed = 2 };

int Bin(double value, double max) {
  return std::clamp(static_cast<int>(value / max * kBins), 0, kBins - 1);
}

}  // namespace

Eigen::VectorXf ComputeEsf(const Eigen::Matrix3Xd& points) {
  const Eigen::Index n = points.cols();
  const Eigen::Vector3d centroid = points.rowwise().mean();
  double radius = 0;
  for (Eigen::Index i = 0; i < n; ++i) radius = std::max(radius, (points.col(i) - centroid).norm());
  if (!(radius > 0)) radius = 1;
  // Grid coordinates in [1, kGrid - 1): the farthest point at kGrid/2 - 1
  // from the centre.
  const double scale = (kGrid / 2 - 1) / radius;
  Eigen::Matrix3Xd g(3, n);
  std::vector<char> occupied(static_cast<size_t>(kGrid) * kGrid * kGrid, 0);
  auto voxel = [](const Eigen::Vector3d& p) {
    return Eigen::Vector3i(std::clamp(static_cast<int>(std::floor(p.x())), 0, kGrid - 1),
                           std::clamp(static_cast<int>(std::floor(p.y())), 0, kGrid - 1),
                           std::clamp(static_cast<int>(std::floor(p.z())), 0, kGrid - 1));
  };
  auto index = [](const Eigen::Vector3i& v) {
    return (static_cast<size_t>(v.z()) * kGrid + static_cast<size_t>(v.y())) * kGrid +
           static_cast<size_t>(v.x());
  };
  for (Eigen::Index i = 0; i < n; ++i) {
    g.col(i) = (points.col(i) - centroid) * scale + Eigen::Vector3d::Constant(kGrid / 2);
    occupied[index(voxel(g.col(i)))] = 1;
  }
  // The segment a -> b sampled once per voxel step: the fraction of its
  // interior samples (end voxels excluded) on the surface.
  auto line = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b, double* ratio) {
    const Eigen::Vector3i va = voxel(a), vb = voxel(b);
    const int steps = (vb - va).cwiseAbs().maxCoeff();
    int inside = 0, total = 0;
    for (int s = 1; s < steps; ++s) {
      const Eigen::Vector3i v = voxel(a + (b - a) * (static_cast<double>(s) / steps));
      if (v == va || v == vb) continue;
      ++total;
      inside += occupied[index(v)];
    }
    *ratio = total > 0 ? static_cast<double>(inside) / total : 1.0;
    return total == 0 || inside == total ? kIn : inside == 0 ? kOut : kMixed;
  };

  Eigen::VectorXf h = Eigen::VectorXf::Zero(10 * kBins);
  auto add = [&](int histogram, int bin) { h(histogram * kBins + bin) += 1.0f; };
  const double max_distance = 2.0 * (kGrid / 2 - 1);
  // The largest triangle inscribed in that sphere is equilateral.
  const double max_root_area = std::sqrt(std::sqrt(3.0) / 4.0 * 3.0) * (kGrid / 2 - 1);
  std::mt19937_64 rng(kSeed);
  std::uniform_int_distribution<Eigen::Index> pick(0, n - 1);
  for (int s = 0; s < kSamples; ++s) {
    const Eigen::Vector3d p[3] = {g.col(pick(rng)), g.col(pick(rng)), g.col(pick(rng))};
    LineClass cls[3];  // of the side opposite corner k: p[k+1] - p[k+2]
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d& a = p[(k + 1) % 3];
      const Eigen::Vector3d& b = p[(k + 2) % 3];
      double ratio = 0;
      cls[k] = line(a, b, &ratio);
      add(cls[k] == kIn ? 0 : cls[k] == kOut ? 1 : 2, Bin((b - a).norm(), max_distance));
      if (cls[k] == kMixed) add(3, Bin(ratio, 1.0 + 1e-9));
    }
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d u = p[(k + 1) % 3] - p[k], v = p[(k + 2) % 3] - p[k];
      if (u.norm() == 0 || v.norm() == 0) continue;
      const double angle = std::acos(std::clamp(u.normalized().dot(v.normalized()), -1.0, 1.0));
      add(4 + cls[k], Bin(angle, M_PI + 1e-9));
    }
    const double area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).norm();
    const int ins = (cls[0] == kIn) + (cls[1] == kIn) + (cls[2] == kIn);
    const int outs = (cls[0] == kOut) + (cls[1] == kOut) + (cls[2] == kOut);
    add(ins == 3 ? 7 : outs == 3 ? 8 : 9, Bin(std::sqrt(area), max_root_area));
  }
  return h / static_cast<float>(kSamples);
}

}  // namespace percept::recognition3d::internal
