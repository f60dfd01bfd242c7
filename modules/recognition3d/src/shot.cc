#include "shot.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <vector>

#include "percept/core/parallel.h"

namespace percept::recognition3d::internal {
namespace {

// The histogram: 32 volumes (8 azimuth sectors x 2 elevations x 2 radial
// shells) of 11 slots each, of which the cosine interpolation uses 10 as a
// circle (slot 10 only takes direct votes): the layout of PCL's
// SHOTEstimation, kept so that our descriptors match PCL's.
constexpr int kCosineBins = 10;
constexpr int kSlots = kCosineBins + 1;
constexpr int kVolumes = 32;
constexpr int kLength = kVolumes * kSlots;  // 352
constexpr double kPi = 3.14159265358979323846;

// atan(a) for a in [0, 1] within 2.5e-7 rad, and acos(c) for c in [-1, 1]
// within 9e-8 rad: polynomials fitted (minimax by reweighted least squares)
// for SHOT's inner loop, where the library calls took a third of the time.
double AtanUnit(double a) {
  const double s = a * a;
  return a * (0.999996112613 +
              s * (-0.333173715827 +
                   s * (0.19807848107 +
                        s * (-0.132334682341 +
                             s * (0.0796260139682 + s * (-0.0336062828574 + s * 0.00681248534241))))));
}

// atan2(y, x) for (x, y) != (0, 0), in (-pi, pi]; +pi for y = +0, x < 0.
double Atan2(double y, double x) {
  const double ax = std::abs(x), ay = std::abs(y);
  double r = ay > ax ? kPi / 2 - AtanUnit(ax / ay) : AtanUnit(ay / ax);
  if (x < 0) r = kPi - r;
  return y < 0 ? -r : r;
}

double Acos(double c) {
  const double x = std::abs(c);
  const double r =
      std::sqrt(1 - x) *
      (1.57079623844 +
       x * (-0.214591074327 +
            x * (0.0888357500246 +
                 x * (-0.0491969025594 +
                      x * (0.0277619114628 + x * (-0.0120025065001 + x * 0.00261142096855))))));
  return c < 0 ? kPi - r : r;
}

struct Scratch {
  std::vector<int> idx;
  std::vector<double> d2;
  std::vector<Eigen::Vector3d> diff;  // neighbours distinct from the keypoint, minus it
  std::vector<double> diff_d2;
  std::vector<int> order;
};

// Points axis v towards the side that holds more of the neighbours. On a tie,
// the 5 neighbours around the median distance decide (3 of them strictly on
// the positive side keep v).
void Disambiguate(Scratch* s, Eigen::Vector3d* v) {
  const int n = static_cast<int>(s->diff.size());
  int positive = 0;
  for (const Eigen::Vector3d& d : s->diff) positive += d.dot(*v) >= 0;
  const int balance = 2 * positive - n;
  if (balance > 0) return;
  if (balance < 0) {
    *v = -*v;
    return;
  }
  s->order.resize(static_cast<size_t>(n));
  std::iota(s->order.begin(), s->order.end(), 0);
  std::stable_sort(s->order.begin(), s->order.end(), [&](int a, int b) {
    return s->diff_d2[static_cast<size_t>(a)] < s->diff_d2[static_cast<size_t>(b)];
  });
  const int median = n / 2;
  int votes = 0;
  for (int i = median - 2; i <= median + 2; ++i) {
    votes += s->diff[static_cast<size_t>(s->order[static_cast<size_t>(i)])].dot(*v) > 0;
  }
  if (votes < 3) *v = -*v;
}

// The SHOT local reference frame: the eigenvectors of the neighbours'
// scatter about the keypoint p, each weighted by (radius - distance); x the
// largest, z the smallest, each disambiguated, y = z x x. Rows of *rf are x,
// y, z. False with fewer than 5 neighbours distinct from p.
bool LocalFrame(const Eigen::Matrix3Xd& surface, const Eigen::Vector3d& p, double radius, Scratch* s,
                Eigen::Matrix3f* rf) {
  s->diff.clear();
  s->diff_d2.clear();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  double sum = 0;
  for (size_t i = 0; i < s->idx.size(); ++i) {
    const Eigen::Vector3d d = surface.col(s->idx[i]) - p;
    if (d.x() == 0 && d.y() == 0 && d.z() == 0) continue;
    const double w = radius - std::sqrt(s->d2[i]);
    cov.noalias() += w * d * d.transpose();
    sum += w;
    s->diff.push_back(d);
    s->diff_d2.push_back(s->d2[i]);
  }
  if (s->diff.size() < 5) return false;
  cov /= sum;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(cov);
  if (!solver.eigenvalues().allFinite() || !solver.eigenvectors().allFinite()) return false;
  Eigen::Vector3d x = solver.eigenvectors().col(2);
  Eigen::Vector3d z = solver.eigenvectors().col(0);
  Disambiguate(s, &x);
  Disambiguate(s, &z);
  rf->row(0) = x.cast<float>().transpose();
  rf->row(2) = z.cast<float>().transpose();
  rf->row(1) = rf->row(2).cross(rf->row(0));
  return true;
}

// Every neighbour with a finite normal, other than p itself, votes with
// weight 4 spread over its volume and the adjacent ones: linearly in the
// cosine between its normal and z (10 bins, circular), in distance (shells
// split at radius / 2), in elevation (split at the tangent plane) and in
// azimuth (45-degree sectors starting at -180 degrees). The histogram is then
// scaled to unit L2 norm; false when it is zero or not finite.
bool Histogram(const Eigen::Matrix3Xd& surface, const Eigen::Matrix3Xf& normals,
               const Eigen::Vector3d& p, const Eigen::Matrix3f& rf, double radius,
               const Scratch& s, float* shot) {
  std::fill(shot, shot + kLength, 0.0f);
  const Eigen::Vector3f fx = rf.row(0).transpose();
  const Eigen::Vector3f fy = rf.row(1).transpose();
  const Eigen::Vector3f fz = rf.row(2).transpose();
  const double r14 = radius / 4, r12 = radius / 2, r34 = radius * 3 / 4;
  for (size_t i = 0; i < s.idx.size(); ++i) {
    const int j = s.idx[i];
    const Eigen::Vector3f nj = normals.col(j);
    if (!nj.allFinite()) continue;
    const double dist = std::sqrt(s.d2[i]);
    if (dist < 1e-15) continue;
    const float cosine = std::clamp(nj.dot(fz), -1.0f, 1.0f);
    double bin = (1.0 + cosine) * kCosineBins / 2;
    const Eigen::Vector3f delta = (surface.col(j) - p).cast<float>();
    float x = delta.dot(fx), y = delta.dot(fy), z = delta.dot(fz);
    if (std::abs(x) < 1e-30f) x = 0;
    if (std::abs(y) < 1e-30f) y = 0;
    if (std::abs(z) < 1e-30f) z = 0;

    // The volume: azimuth sector (0..7, from -180 degrees) * 4 + outer shell
    // * 2 + upper half.
    const bool upper_plane = y > 0 || (y == 0 && x < 0);
    const bool right = x > 0 || (x == 0 && y > 0);
    const bool odd_quadrant = right ? !upper_plane : upper_plane;
    int volume = (upper_plane ? 16 : 0) + (odd_quadrant ? 8 : 0);
    if (x * y > 0 || x == 0) {
      volume += std::abs(x) >= std::abs(y) ? 0 : 4;
    } else {
      volume += std::abs(x) > std::abs(y) ? 4 : 0;
    }
    if (z > 0) volume += 1;
    const bool outer = dist > r12;
    if (outer) volume += 2;

    const int step = static_cast<int>(std::floor(bin + 0.5));
    bin -= step;
    double weight = 1 - std::abs(bin);
    const int base = volume * kSlots;
    if (bin > 0) {
      shot[base + (step + 1) % kCosineBins] += static_cast<float>(bin);
    } else {
      shot[base + (step - 1 + kCosineBins) % kCosineBins] -= static_cast<float>(bin);
    }

    if (outer) {
      const double d = (dist - r34) / r12;
      if (dist > r34) {
        weight += 1 - d;
      } else {
        weight += 1 + d;
        shot[(volume - 2) * kSlots + step] -= static_cast<float>(d);
      }
    } else {
      const double d = (dist - r14) / r12;
      if (dist < r14) {
        weight += 1 + d;
      } else {
        weight += 1 - d;
        shot[(volume + 2) * kSlots + step] += static_cast<float>(d);
      }
    }

    const double inclination = Acos(std::clamp(z / dist, -1.0, 1.0));
    if (z <= 0) {
      const double d = (inclination - 3 * kPi / 4) / (kPi / 2);
      if (inclination > 3 * kPi / 4) {
        weight += 1 - d;
      } else {
        weight += 1 + d;
        shot[(volume + 1) * kSlots + step] -= static_cast<float>(d);
      }
    } else {
      const double d = (inclination - kPi / 4) / (kPi / 2);
      if (inclination < kPi / 4) {
        weight += 1 + d;
      } else {
        weight += 1 - d;
        shot[(volume - 1) * kSlots + step] += static_cast<float>(d);
      }
    }

    if (x != 0 || y != 0) {
      const double azimuth = Atan2(y, x);
      const int sector = volume >> 2;
      const double centre = -7 * kPi / 8 + sector * kPi / 4;
      const double d = std::clamp((azimuth - centre) / (kPi / 4), -0.5, 0.5);
      if (d > 0) {
        weight += 1 - d;
        shot[((volume + 4) % kVolumes) * kSlots + step] += static_cast<float>(d);
      } else {
        weight += 1 + d;
        shot[((volume - 4 + kVolumes) % kVolumes) * kSlots + step] -= static_cast<float>(d);
      }
    }
    shot[base + step] += static_cast<float>(weight);
  }
  double norm2 = 0;
  for (int b = 0; b < kLength; ++b) norm2 += static_cast<double>(shot[b]) * shot[b];
  if (!(norm2 > 0) || !std::isfinite(norm2)) return false;
  // Every vote puts at least 1.5 into its own slot (all contributions are
  // non-negative), so a non-zero finite norm is at least 1.5 and the scaled
  // bins stay finite: the histogram is usable.
  const auto scale = static_cast<float>(1 / std::sqrt(norm2));
  for (int b = 0; b < kLength; ++b) shot[b] *= scale;
  return true;
}

}  // namespace

Status ComputeShot(const Eigen::Matrix3Xd& surface, const Eigen::Matrix3Xf& normals,
                   const cloud::KdTree& tree, const std::vector<int>& keypoints,
                   const DescriptorOptions& options, Descriptors* out) {
  const auto n = static_cast<Eigen::Index>(keypoints.size());
  out->values.setZero(kLength, n);
  out->frames.setConstant(9, n, std::numeric_limits<float>::quiet_NaN());
  const int threads = ResolveThreads(options.threads, keypoints.size());
  std::vector<Scratch> scratch(static_cast<size_t>(threads));
  return ParallelFor(keypoints.size(), threads, [&](size_t k, int worker) {
    if (!out->valid[k]) return Status::Ok();
    Scratch& s = scratch[static_cast<size_t>(worker)];
    const Eigen::Vector3d p = surface.col(keypoints[k]);
    tree.Radius(p, options.radius, &s.idx, &s.d2);
    Eigen::Matrix3f rf;
    const auto c = static_cast<Eigen::Index>(k);
    if (static_cast<int>(s.idx.size()) < options.min_neighbors ||
        !LocalFrame(surface, p, options.radius, &s, &rf) ||
        !Histogram(surface, normals, p, rf, options.radius, s, out->values.col(c).data())) {
      out->values.col(c).setZero();
      out->valid[k] = 0;
      return Status::Ok();
    }
    // Columns of world from local: the x, y, z axes one after another.
    out->frames.col(c) << rf.row(0).transpose(), rf.row(1).transpose(), rf.row(2).transpose();
    return Status::Ok();
  });
}

}  // namespace percept::recognition3d::internal
