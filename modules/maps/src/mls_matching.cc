// MLS map matching: ICP over patch feature points in three classes
// (traversable, non-traversable, vertical), point-to-plane, correspondences
// only within a class, the error the weighted sum of the per-class mean
// squared distances.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "percept/cloud/kdtree.h"
#include "percept/core/parallel.h"
#include "percept/maps/mls_map.h"

namespace percept::maps {

Status MlsMatchOptions::Check() const {
  auto positive = [](double v) { return v > 0 && std::isfinite(v); };
  if (max_iterations < 1) {
    return InvalidArgument("max_iterations must be >= 1, got " + std::to_string(max_iterations));
  }
  if (!positive(max_correspondence_distance)) {
    return InvalidArgument("max_correspondence_distance must be > 0 (metres), got " +
                           std::to_string(max_correspondence_distance));
  }
  if (!(final_correspondence_distance >= 0) || !std::isfinite(final_correspondence_distance)) {
    return InvalidArgument("final_correspondence_distance must be >= 0 (metres), got " +
                           std::to_string(final_correspondence_distance));
  }
  if (!(distance_decay > 0 && distance_decay <= 1)) {
    return InvalidArgument("distance_decay must be in (0, 1], got " +
                           std::to_string(distance_decay));
  }
  if (max_points_per_class < 1) {
    return InvalidArgument("max_points_per_class must be >= 1, got " +
                           std::to_string(max_points_per_class));
  }
  if (!(vertical_sample_step >= 0) || !std::isfinite(vertical_sample_step)) {
    return InvalidArgument("vertical_sample_step must be >= 0 (metres), got " +
                           std::to_string(vertical_sample_step));
  }
  double sum = 0;
  for (double w : class_weights) {
    if (!(w >= 0) || !std::isfinite(w)) {
      return InvalidArgument("class_weights must be >= 0, got " + std::to_string(w));
    }
    sum += w;
  }
  if (!(sum > 0)) return InvalidArgument("class_weights must not all be 0");
  if (normal_neighbors < 3) {
    return InvalidArgument("normal_neighbors must be >= 3, got " +
                           std::to_string(normal_neighbors));
  }
  if (!(convergence_translation >= 0) || !(convergence_rotation_deg >= 0)) {
    return InvalidArgument("convergence thresholds must be >= 0");
  }
  if (!positive(min_sigma)) {
    return InvalidArgument("min_sigma must be > 0 (metres), got " + std::to_string(min_sigma));
  }
  if (!(min_fitness >= 0 && min_fitness <= 1)) {
    return InvalidArgument("min_fitness must be in [0, 1], got " + std::to_string(min_fitness));
  }
  return Status::Ok();
}

namespace {

constexpr PatchClass kClasses[3] = {PatchClass::kTraversable, PatchClass::kNonTraversable,
                                    PatchClass::kVertical};

// Feature points of one class; `patch` maps each point to its patch (an
// index into `patch_xy`, one entry per patch of the class).
struct Features {
  std::vector<Eigen::Vector3d> points;
  std::vector<uint32_t> patch;
  std::vector<Eigen::Vector2d> patch_xy;
};

Features CollectFeatures(const MlsMap& map, PatchClass cls, double step) {
  Features f;
  for (const CellIndex& c : map.Cells()) {
    for (const MlsPatch& p : *map.Patches(c)) {
      if (p.cls != cls) continue;
      const uint32_t id = static_cast<uint32_t>(f.patch_xy.size());
      f.patch_xy.emplace_back(p.x, p.y);
      if (cls == PatchClass::kVertical && p.IsVertical()) {
        const int intervals = std::max(1, static_cast<int>(std::ceil(p.depth / step - 1e-9)));
        for (int k = 0; k <= intervals; ++k) {
          f.points.emplace_back(p.x, p.y, p.mean - p.depth * k / intervals);
          f.patch.push_back(id);
        }
      } else {
        f.points.emplace_back(p.x, p.y, p.mean);
        f.patch.push_back(id);
      }
    }
  }
  return f;
}

Eigen::Matrix3Xd ToMatrix(const std::vector<Eigen::Vector3d>& v) {
  Eigen::Matrix3Xd m(3, static_cast<Eigen::Index>(v.size()));
  for (size_t i = 0; i < v.size(); ++i) m.col(static_cast<Eigen::Index>(i)) = v[i];
  return m;
}

// A target class: its points, a k-d tree and a normal per point (zero when
// undefined: such points are never used).
struct TargetClass {
  Eigen::Matrix3Xd points;
  std::vector<Eigen::Vector3d> normals;
  std::unique_ptr<cloud::KdTree> tree;
};

// Normals of horizontal patches: PCA of the neighbouring horizontal feature
// points (both horizontal classes), oriented up.
void HorizontalNormals(const Features& f, const cloud::KdTree& all_horizontal,
                       const Eigen::Matrix3Xd& all_points, int k, double radius,
                       std::vector<Eigen::Vector3d>* normals) {
  normals->assign(f.points.size(), Eigen::Vector3d::Zero());
  std::vector<int> idx;
  std::vector<double> d2;
  for (size_t i = 0; i < f.points.size(); ++i) {
    all_horizontal.Knn(f.points[i], k, &idx, &d2, radius * radius);
    if (idx.size() < 3) {
      (*normals)[i] = Eigen::Vector3d::UnitZ();
      continue;
    }
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int j : idx) mean += all_points.col(j);
    mean /= static_cast<double>(idx.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int j : idx) {
      const Eigen::Vector3d d = all_points.col(j) - mean;
      cov += d * d.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    Eigen::Vector3d n = es.eigenvectors().col(0);
    // A line of points (one row of cells) leaves the normal undefined about
    // the line: fall back to up.
    if (es.eigenvalues()(1) < 1e-6 * es.eigenvalues()(2) + 1e-12) n = Eigen::Vector3d::UnitZ();
    if (n.z() < 0) n = -n;
    (*normals)[i] = n;
  }
}

// Normals of vertical patches: horizontal, across the principal direction of
// the xy layout of the neighbouring vertical patches. Undefined (zero) with
// fewer than 3 neighbours or no dominant direction.
void VerticalNormals(const Features& f, int k, double radius,
                     std::vector<Eigen::Vector3d>* normals) {
  Eigen::Matrix3Xd xy0(3, static_cast<Eigen::Index>(f.patch_xy.size()));
  for (size_t i = 0; i < f.patch_xy.size(); ++i) {
    xy0.col(static_cast<Eigen::Index>(i)) << f.patch_xy[i].x(), f.patch_xy[i].y(), 0.0;
  }
  std::vector<Eigen::Vector3d> patch_normal(f.patch_xy.size(), Eigen::Vector3d::Zero());
  if (!f.patch_xy.empty()) {
    const cloud::KdTree tree(xy0);
    std::vector<int> idx;
    std::vector<double> d2;
    for (size_t i = 0; i < f.patch_xy.size(); ++i) {
      tree.Knn(xy0.col(static_cast<Eigen::Index>(i)), k, &idx, &d2, radius * radius);
      if (idx.size() < 3) continue;
      Eigen::Vector2d mean = Eigen::Vector2d::Zero();
      for (int j : idx) mean += f.patch_xy[static_cast<size_t>(j)];
      mean /= static_cast<double>(idx.size());
      Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
      for (int j : idx) {
        const Eigen::Vector2d d = f.patch_xy[static_cast<size_t>(j)] - mean;
        cov += d * d.transpose();
      }
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov);
      if (!(es.eigenvalues()(1) > 0) || es.eigenvalues()(0) > 0.5 * es.eigenvalues()(1)) continue;
      const Eigen::Vector2d n = es.eigenvectors().col(0);
      patch_normal[i] = Eigen::Vector3d(n.x(), n.y(), 0).normalized();
    }
  }
  normals->resize(f.points.size());
  for (size_t i = 0; i < f.points.size(); ++i) (*normals)[i] = patch_normal[f.patch[i]];
}

std::vector<Eigen::Vector3d> Subsample(const std::vector<Eigen::Vector3d>& v, size_t max) {
  if (v.size() <= max) return v;
  std::vector<Eigen::Vector3d> out(max);
  for (size_t i = 0; i < max; ++i) {
    out[i] = v[static_cast<size_t>(static_cast<double>(i) * v.size() / max)];
  }
  return out;
}

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

struct ClassSums {
  Mat6 h = Mat6::Zero();
  Vec6 b = Vec6::Zero();
  double sse = 0;
  size_t n = 0;        // residuals
  size_t matched = 0;  // source points with a correspondence
  void Add(const ClassSums& o) {
    h += o.h;
    b += o.b;
    sse += o.sse;
    n += o.n;
    matched += o.matched;
  }
};

Eigen::Quaterniond ExpRotation(const Eigen::Vector3d& phi) {
  const double angle = phi.norm();
  if (angle < 1e-15) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, phi / angle));
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

}  // namespace

Eigen::Matrix3Xd MlsFeaturePoints(const MlsMap& map, PatchClass cls, double vertical_step) {
  return ToMatrix(CollectFeatures(map, cls, vertical_step > 0 ? vertical_step : 1.0).points);
}

StatusOr<MlsMatchResult> MatchMlsMaps(const MlsMap& source_in, const MlsMap& target_in,
                                      const Rigid3& init, const MlsMatchOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  PERCEPT_RETURN_IF_ERROR(options.Check());
  std::unique_ptr<MlsMap> source_copy, target_copy;
  const MlsMap* source = &source_in;
  const MlsMap* target = &target_in;
  if (!source->classified()) {
    source_copy = std::make_unique<MlsMap>(source_in);
    source_copy->Classify();
    source = source_copy.get();
  }
  if (!target->classified()) {
    target_copy = std::make_unique<MlsMap>(target_in);
    target_copy->Classify();
    target = target_copy.get();
  }
  const double cell = target->options().cell_size;
  const double step = options.vertical_sample_step > 0 ? options.vertical_sample_step : cell;
  const double d_final = options.final_correspondence_distance > 0
                             ? options.final_correspondence_distance
                             : 1.5 * cell;
  const int threads = ResolveThreads(options.threads, 1 << 20);

  // Target classes with normals; source classes sub-sampled.
  std::array<Features, 3> tf;
  for (int c = 0; c < 3; ++c) tf[c] = CollectFeatures(*target, kClasses[c], step);
  std::vector<Eigen::Vector3d> horizontal = tf[0].points;
  horizontal.insert(horizontal.end(), tf[1].points.begin(), tf[1].points.end());
  const Eigen::Matrix3Xd horizontal_points = ToMatrix(horizontal);
  const cloud::KdTree horizontal_tree(horizontal_points);
  std::array<TargetClass, 3> target_classes;
  std::array<std::vector<Eigen::Vector3d>, 3> src;
  size_t total_source = 0;
  bool any = false;
  for (int c = 0; c < 3; ++c) {
    if (options.class_weights[c] <= 0) continue;
    TargetClass& t = target_classes[c];
    t.points = ToMatrix(tf[c].points);
    if (c < 2) {
      HorizontalNormals(tf[c], horizontal_tree, horizontal_points, options.normal_neighbors,
                        2.5 * cell, &t.normals);
    } else {
      VerticalNormals(tf[c], 2 * options.normal_neighbors, 5.0 * cell, &t.normals);
    }
    t.tree = std::make_unique<cloud::KdTree>(t.points);
    src[c] = Subsample(CollectFeatures(*source, kClasses[c], step).points,
                       static_cast<size_t>(options.max_points_per_class));
    total_source += src[c].size();
    if (!src[c].empty() && t.points.cols() > 0) any = true;
  }
  if (!any) {
    return FailedPrecondition(
        "MLS matching: the source and the target share no patches of a weighted class "
        "(source " + std::to_string(source->num_patches()) + " patches, target " +
        std::to_string(target->num_patches()) + ")");
  }
  // Linearise about the target's centroid (conditioning for large coordinates).
  Eigen::Vector3d c0 = Eigen::Vector3d::Zero();
  size_t nc0 = 0;
  for (int c = 0; c < 3; ++c) {
    for (Eigen::Index i = 0; i < target_classes[c].points.cols(); ++i) {
      c0 += target_classes[c].points.col(i);
      ++nc0;
    }
  }
  if (nc0 > 0) c0 /= static_cast<double>(nc0);

  Eigen::Quaterniond rot = init.rotation.normalized();
  Eigen::Vector3d trans = init.translation;

  // Correspondence sums of class c at distance d (J for the left perturbation
  // about c0).
  auto accumulate = [&](int c, double d, ClassSums* total) {
    const std::vector<Eigen::Vector3d>& s = src[c];
    const TargetClass& t = target_classes[c];
    *total = ClassSums();
    if (s.empty() || !t.tree || t.tree->empty()) return;
    const Eigen::Matrix3d r = rot.toRotationMatrix();
    constexpr size_t kChunk = 2048;
    const size_t chunks = (s.size() + kChunk - 1) / kChunk;
    const int nt = std::max(1, std::min(threads, static_cast<int>(chunks)));
    std::vector<ClassSums> per(static_cast<size_t>(nt));
    const double d2max = d * d;
    (void)ParallelFor(chunks, nt, [&](size_t chunk, int worker) {
      ClassSums& acc = per[static_cast<size_t>(worker)];
      const size_t end = std::min(s.size(), (chunk + 1) * kChunk);
      for (size_t i = chunk * kChunk; i < end; ++i) {
        const Eigen::Vector3d q = r * s[i] + trans;
        double dist2 = 0;
        const int j = t.tree->Nearest(q, d2max, &dist2);
        if (j < 0) continue;
        ++acc.matched;
        const Eigen::Vector3d& normal = t.normals[static_cast<size_t>(j)];
        const Eigen::Vector3d diff = q - t.points.col(j);
        auto add = [&](const Eigen::Vector3d& n) {
          const double res = n.dot(diff);
          Vec6 jac;
          jac.head<3>() = n;
          jac.tail<3>() = (q - c0).cross(n);
          acc.h.noalias() += jac * jac.transpose();
          acc.b += jac * res;
          acc.sse += res * res;
          ++acc.n;
        };
        if (normal.squaredNorm() > 0) {
          add(normal);
        } else {
          // A vertical patch without a dominant direction (a pole, a
          // corner): point-to-point in the horizontal plane.
          add(Eigen::Vector3d::UnitX());
          add(Eigen::Vector3d::UnitY());
        }
      }
      return Status::Ok();
    });
    for (const ClassSums& p : per) total->Add(p);
  };

  MlsMatchResult result;
  double d = std::max(options.max_correspondence_distance, d_final);
  for (int it = 0; it < options.max_iterations; ++it) {
    Mat6 h = Mat6::Zero();
    Vec6 b = Vec6::Zero();
    size_t used = 0;
    for (int c = 0; c < 3; ++c) {
      if (options.class_weights[c] <= 0) continue;
      ClassSums sums;
      accumulate(c, d, &sums);
      if (sums.matched == 0) continue;
      const double w = options.class_weights[c] / static_cast<double>(sums.matched);
      h += w * sums.h;
      b += w * sums.b;
      used += sums.n;
    }
    result.iterations = it + 1;
    if (used < 6) {
      result.failure = "only " + std::to_string(used) + " correspondences within " +
                       std::to_string(d) + " m at iteration " + std::to_string(it + 1);
      break;
    }
    const double damping = 1e-9 * std::max(1e-12, h.trace());
    const Vec6 delta = -(h + damping * Mat6::Identity()).ldlt().solve(b);
    if (!delta.allFinite()) {
      result.failure = "the linear system is singular at iteration " + std::to_string(it + 1);
      break;
    }
    const Eigen::Vector3d rho = delta.head<3>(), phi = delta.tail<3>();
    const Eigen::Quaterniond dq = ExpRotation(phi);
    rot = (dq * rot).normalized();
    trans = dq * (trans - c0) + c0 + rho;
    const bool at_final = d <= d_final * (1 + 1e-12);
    if (at_final && rho.norm() < options.convergence_translation &&
        phi.norm() * 180 / M_PI < options.convergence_rotation_deg) {
      result.converged = true;
      break;
    }
    d = std::max(d_final, d * options.distance_decay);
  }

  // Final metrics and information at the final distance.
  result.transform = Rigid3(rot, trans);
  Mat6 h_left = Mat6::Zero();
  double sse = 0;
  size_t matched = 0, residuals = 0;
  for (int c = 0; c < 3; ++c) {
    result.class_source_points[c] = src[c].size();
    if (options.class_weights[c] <= 0) continue;
    ClassSums sums;
    accumulate(c, d_final, &sums);
    result.class_correspondences[c] = sums.matched;
    result.class_rmse[c] = sums.n > 0 ? std::sqrt(sums.sse / static_cast<double>(sums.n)) : 0;
    h_left += sums.h;
    sse += sums.sse;
    residuals += sums.n;
    matched += sums.matched;
  }
  result.fitness = total_source > 0 ? static_cast<double>(matched) / total_source : 0;
  result.rmse = residuals > 0 ? std::sqrt(sse / static_cast<double>(residuals)) : 0;
  if (residuals > 6) {
    const double var = std::max(options.min_sigma * options.min_sigma,
                                sse / static_cast<double>(residuals - 6));
    // Left perturbation about c0 -> right perturbation (source frame):
    // delta_left = Ad(T') delta_right, T' = (R, t - c0).
    const Eigen::Matrix3d r = rot.toRotationMatrix();
    Mat6 ad = Mat6::Zero();
    ad.topLeftCorner<3, 3>() = r;
    ad.topRightCorner<3, 3>() = Skew(trans - c0) * r;
    ad.bottomRightCorner<3, 3>() = r;
    result.information = ad.transpose() * h_left * ad / var;
  }
  if (result.failure.empty() && result.fitness < options.min_fitness) {
    result.failure = "fitness " + std::to_string(result.fitness) + " < min_fitness " +
                     std::to_string(options.min_fitness);
  }
  result.success = result.failure.empty();
  result.time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace percept::maps
