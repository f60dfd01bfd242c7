#include "percept/recognition3d/descriptors.h"

#include <flann/flann.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "pcl_descriptors.h"
#include "shot.h"
#include "percept/cloud/kdtree.h"
#include "percept/core/parallel.h"
#include "percept/core/strings.h"

namespace percept::recognition3d {
namespace {

// Our spin images: for each neighbour q of keypoint p (normal n) within the
// radius, alpha = |d - (n.d) n| and beta = n.d (d = q - p), splatted
// bilinearly into (w + 1) x (2w + 1) bins of size radius / w, then scaled to
// unit L2 norm. Neighbours whose normal is more than 60 degrees from n (either
// side) are left out, as Johnson's support angle does against clutter.
void SpinImages(const Eigen::Matrix3Xd& surface, const Eigen::Matrix3Xf& normals,
                const cloud::KdTree& tree, const std::vector<int>& keypoints,
                const DescriptorOptions& o, Descriptors* out) {
  const int w = o.spin_width;
  const int rows = w + 1, cols = 2 * w + 1;
  const double bin = o.radius / w;
  constexpr double kSupportCos = 0.5;
  const int threads = ResolveThreads(o.threads, keypoints.size());
  std::vector<std::vector<int>> idx(static_cast<size_t>(threads));
  std::vector<std::vector<double>> d2(static_cast<size_t>(threads));
  Status ignored = ParallelFor(keypoints.size(), threads, [&](size_t k, int worker) {
    const auto c = static_cast<Eigen::Index>(k);
    out->values.col(c).setZero();
    if (!out->valid[k]) return Status::Ok();
    const int i = keypoints[k];
    const Eigen::Vector3d p = surface.col(i);
    const Eigen::Vector3d n = normals.col(i).cast<double>();
    if (!n.allFinite()) {
      out->valid[k] = 0;
      return Status::Ok();
    }
    tree.Radius(p, o.radius, &idx[worker], &d2[worker]);
    Eigen::Map<Eigen::MatrixXf> image(out->values.col(c).data(), rows, cols);
    for (int j : idx[worker]) {
      const Eigen::Vector3f nj = normals.col(j);
      if (!nj.allFinite() || std::abs(nj.cast<double>().dot(n)) < kSupportCos) continue;
      const Eigen::Vector3d d = surface.col(j) - p;
      const double beta = n.dot(d);
      const double alpha = std::sqrt(std::max(0.0, d.squaredNorm() - beta * beta));
      const double a = alpha / bin, b = beta / bin + w;
      const int ia = static_cast<int>(std::floor(a)), ib = static_cast<int>(std::floor(b));
      const double fa = a - ia, fb = b - ib;
      for (int da = 0; da < 2; ++da) {
        for (int db = 0; db < 2; ++db) {
          const int r = ia + da, s = ib + db;
          if (r < 0 || r >= rows || s < 0 || s >= cols) continue;
          image(r, s) += static_cast<float>((da ? fa : 1 - fa) * (db ? fb : 1 - fb));
        }
      }
    }
    const float norm = out->values.col(c).norm();
    if (norm > 0) {
      out->values.col(c) /= norm;
    } else {
      out->valid[k] = 0;
    }
    return Status::Ok();
  });
  (void)ignored;
}

// The k (1 or 2) nearest valid model descriptors of each valid scene one,
// exactly, by brute force: squared distances |m|^2 + |s|^2 - 2 m.s from one
// matrix product per block of scene descriptors (in high dimensions a k-d
// tree visits nearly every leaf anyway), then the winners' distances
// recomputed directly. nn holds indices into model_ids, dist squared
// distances, k per scene descriptor.
void ExactNearest(const Descriptors& model, const std::vector<int>& model_ids,
                  const Descriptors& scene, const std::vector<int>& scene_ids, int k, int threads,
                  std::vector<int>* nn, std::vector<float>* dist) {
  const Eigen::Index dim = model.values.rows();
  const auto m = static_cast<Eigen::Index>(model_ids.size());
  Eigen::MatrixXf data(dim, m);
  for (Eigen::Index i = 0; i < m; ++i) data.col(i) = model.values.col(model_ids[static_cast<size_t>(i)]);
  const Eigen::VectorXf data_norms = data.colwise().squaredNorm().transpose();
  constexpr size_t kBlock = 256;
  const size_t blocks = (scene_ids.size() + kBlock - 1) / kBlock;
  const int workers = ResolveThreads(threads, blocks);
  std::vector<Eigen::MatrixXf> queries(static_cast<size_t>(workers)), dots(static_cast<size_t>(workers));
  Status ignored = ParallelFor(blocks, workers, [&](size_t b, int w) {
    const size_t begin = b * kBlock, end = std::min(scene_ids.size(), begin + kBlock);
    const auto count = static_cast<Eigen::Index>(end - begin);
    Eigen::MatrixXf& q = queries[static_cast<size_t>(w)];
    Eigen::MatrixXf& dot = dots[static_cast<size_t>(w)];
    q.resize(dim, count);
    for (Eigen::Index j = 0; j < count; ++j) q.col(j) = scene.values.col(scene_ids[begin + static_cast<size_t>(j)]);
    dot.noalias() = data.transpose() * q;
    for (Eigen::Index j = 0; j < count; ++j) {
      float best[2] = {std::numeric_limits<float>::infinity(), std::numeric_limits<float>::infinity()};
      int arg[2] = {-1, -1};
      for (Eigen::Index i = 0; i < m; ++i) {
        const float d2 = data_norms[i] - 2 * dot(i, j);  // + |s|^2, the same for all i
        if (d2 < best[0]) {
          best[1] = best[0];
          arg[1] = arg[0];
          best[0] = d2;
          arg[0] = static_cast<int>(i);
        } else if (d2 < best[1]) {
          best[1] = d2;
          arg[1] = static_cast<int>(i);
        }
      }
      const size_t out = (begin + static_cast<size_t>(j)) * static_cast<size_t>(k);
      for (int r = 0; r < k; ++r) {
        (*nn)[out + static_cast<size_t>(r)] = arg[r];
        (*dist)[out + static_cast<size_t>(r)] =
            arg[r] < 0 ? std::numeric_limits<float>::infinity()
                       : (data.col(arg[r]) - q.col(j)).squaredNorm();
      }
      // The direct distances may reorder a near tie of the product's.
      if (k == 2 && (*dist)[out + 1] < (*dist)[out]) {
        std::swap((*nn)[out], (*nn)[out + 1]);
        std::swap((*dist)[out], (*dist)[out + 1]);
      }
    }
    return Status::Ok();
  });
  (void)ignored;
}

}  // namespace

StatusOr<DescriptorType> DescriptorTypeFromName(const std::string& name) {
  if (name == "shot") return DescriptorType::kShot;
  if (name == "fpfh") return DescriptorType::kFpfh;
  if (name == "spin") return DescriptorType::kSpin;
  if (name == "pfh") return DescriptorType::kPfh;
  if (name == "3dsc") return DescriptorType::kShapeContext;
  return InvalidArgument("unknown descriptor '" + name + "' (accepted: shot, fpfh, spin, pfh, 3dsc)");
}

const char* DescriptorTypeName(DescriptorType type) {
  switch (type) {
    case DescriptorType::kShot: return "shot";
    case DescriptorType::kFpfh: return "fpfh";
    case DescriptorType::kSpin: return "spin";
    case DescriptorType::kPfh: return "pfh";
    case DescriptorType::kShapeContext: return "3dsc";
  }
  return "?";
}

Status DescriptorOptions::Check() const {
  if (!(radius > 0) || !std::isfinite(radius)) {
    return InvalidArgument("descriptors: radius must be a finite value > 0 (metres), got " +
                           FormatNumber(radius));
  }
  if (spin_width < 2 || spin_width > 64) {
    return InvalidArgument("descriptors: spin_width must be in [2, 64], got " +
                           std::to_string(spin_width));
  }
  if (min_neighbors < 1) {
    return InvalidArgument("descriptors: min_neighbors must be >= 1, got " +
                           std::to_string(min_neighbors));
  }
  if (threads < 0) {
    return InvalidArgument("descriptors: threads must be >= 0 (0 = all cores), got " +
                           std::to_string(threads));
  }
  return Status::Ok();
}

int DescriptorSize(const DescriptorOptions& options) {
  switch (options.type) {
    case DescriptorType::kShot: return 352;
    case DescriptorType::kFpfh: return 33;
    case DescriptorType::kSpin: return (options.spin_width + 1) * (2 * options.spin_width + 1);
    case DescriptorType::kPfh: return 125;
    case DescriptorType::kShapeContext: return 1960;
  }
  return 0;
}

size_t Descriptors::NumValid() const {
  return static_cast<size_t>(std::count(valid.begin(), valid.end(), 1));
}

StatusOr<Descriptors> ComputeDescriptors(const PointSet& surface, const std::vector<int>& keypoints,
                                         const DescriptorOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  if (!surface.HasNormals()) {
    return InvalidArgument("descriptors: the surface has no normals (estimate them first)");
  }
  const Eigen::Index n = surface.positions.cols();
  for (int k : keypoints) {
    if (k < 0 || k >= n) {
      return InvalidArgument("descriptors: keypoint index " + std::to_string(k) +
                             " is outside the surface's " + std::to_string(n) + " points");
    }
  }
  Descriptors out;
  out.type = options.type;
  out.values.resize(DescriptorSize(options), static_cast<Eigen::Index>(keypoints.size()));
  out.valid.assign(keypoints.size(), 0);
  if (keypoints.empty()) return out;

  // Finite points only, relative to their centroid: descriptors do not change
  // under translation, and float keeps its precision near the data.
  std::vector<int> finite_of(static_cast<size_t>(n), -1);
  std::vector<Eigen::Index> finite;
  finite.reserve(static_cast<size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    if (surface.positions.col(i).allFinite()) {
      finite_of[static_cast<size_t>(i)] = static_cast<int>(finite.size());
      finite.push_back(i);
    }
  }
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (Eigen::Index i : finite) centroid += surface.positions.col(i);
  if (!finite.empty()) centroid /= static_cast<double>(finite.size());
  Eigen::Matrix3Xd local(3, static_cast<Eigen::Index>(finite.size()));
  Eigen::Matrix3Xf normals(3, static_cast<Eigen::Index>(finite.size()));
  for (size_t j = 0; j < finite.size(); ++j) {
    local.col(static_cast<Eigen::Index>(j)) = surface.positions.col(finite[j]) - centroid;
    normals.col(static_cast<Eigen::Index>(j)) = surface.normals.col(finite[j]);
  }
  std::vector<int> kp(keypoints.size(), -1);
  for (size_t k = 0; k < keypoints.size(); ++k) kp[k] = finite_of[static_cast<size_t>(keypoints[k])];

  const cloud::KdTree tree(local, 12, options.threads);
  const int threads = ResolveThreads(options.threads, keypoints.size());
  if (options.type == DescriptorType::kShot && !options.pcl_shot) {
    for (size_t k = 0; k < keypoints.size(); ++k) {
      out.valid[k] = kp[k] >= 0 && normals.col(kp[k]).allFinite();
    }
    PERCEPT_RETURN_IF_ERROR(internal::ComputeShot(local, normals, tree, kp,
                                                  options, &out));
    return out;
  }
  // Neighbourhood sizes decide validity (PCL computes a histogram from any
  // non-empty neighbourhood, which from 1-4 points is noise).
  std::vector<std::vector<int>> idx(static_cast<size_t>(threads));
  std::vector<std::vector<double>> d2(static_cast<size_t>(threads));
  std::vector<char> enough(keypoints.size(), 0);
  PERCEPT_RETURN_IF_ERROR(ParallelFor(keypoints.size(), threads, [&](size_t k, int w) {
    if (kp[k] < 0) return Status::Ok();
    tree.Radius(local.col(kp[k]), options.radius, &idx[w], &d2[w]);
    enough[k] = static_cast<int>(idx[w].size()) >= options.min_neighbors &&
                normals.col(kp[k]).allFinite();
    return Status::Ok();
  }));

  // Keypoints with a non-finite position (kp -1, never valid) are computed
  // on a placeholder point and then discarded.
  std::vector<int> kp_safe = kp;
  for (int& k : kp_safe) k = std::max(k, 0);
  if (options.type == DescriptorType::kSpin) {
    out.valid = enough;
    SpinImages(local, normals, tree, kp_safe, options, &out);
    return out;
  }
  // PCL wants finite normals on its search surface: NaN ones are replaced
  // by an arbitrary unit vector, which only affects neighbourhoods that hold
  // such points (the rare ones with fewer than 3 neighbours).
  Eigen::Matrix3Xf safe_normals = normals;
  for (Eigen::Index j = 0; j < safe_normals.cols(); ++j) {
    if (!safe_normals.col(j).allFinite()) safe_normals.col(j) = Eigen::Vector3f::UnitZ();
  }
  const bool more = options.type == DescriptorType::kPfh || options.type == DescriptorType::kShapeContext;
  PERCEPT_RETURN_IF_ERROR(more ? internal::ComputeMorePclDescriptors(local.cast<float>(), safe_normals,
                                                                     kp_safe, options, &out)
                               : internal::ComputePclDescriptors(local.cast<float>(), safe_normals,
                                                                 kp_safe, options, &out));
  for (size_t k = 0; k < keypoints.size(); ++k) out.valid[k] = out.valid[k] && enough[k];
  return out;
}

Status MatchOptions::Check() const {
  if (!(max_distance >= 0) || !std::isfinite(max_distance)) {
    return InvalidArgument("matching: max_distance must be >= 0 (0 = no limit), got " +
                           FormatNumber(max_distance));
  }
  if (!(ratio > 0 && ratio <= 1)) {
    return InvalidArgument("matching: ratio must be in (0, 1] (1 = no ratio test), got " +
                           FormatNumber(ratio));
  }
  if (checks < 1) {
    return InvalidArgument("matching: checks must be >= 1, got " + std::to_string(checks));
  }
  if (threads < 0) {
    return InvalidArgument("matching: threads must be >= 0 (0 = all cores), got " +
                           std::to_string(threads));
  }
  return Status::Ok();
}

StatusOr<std::vector<DescriptorMatch>> MatchDescriptors(const Descriptors& model,
                                                        const Descriptors& scene,
                                                        const MatchOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  if (model.type != scene.type || model.values.rows() != scene.values.rows()) {
    return InvalidArgument(std::string("matching: model descriptors are ") +
                           DescriptorTypeName(model.type) + " (" +
                           std::to_string(model.values.rows()) + " bins) but scene ones are " +
                           DescriptorTypeName(scene.type) + " (" +
                           std::to_string(scene.values.rows()) + " bins)");
  }
  const auto dim = static_cast<size_t>(model.values.rows());
  std::vector<int> model_ids, scene_ids;
  for (size_t i = 0; i < model.size(); ++i) {
    if (model.valid[i]) model_ids.push_back(static_cast<int>(i));
  }
  for (size_t i = 0; i < scene.size(); ++i) {
    if (scene.valid[i]) scene_ids.push_back(static_cast<int>(i));
  }
  std::vector<DescriptorMatch> matches;
  if (model_ids.empty() || scene_ids.empty()) return matches;
  const int k = model_ids.size() >= 2 && options.ratio < 1 ? 2 : 1;
  std::vector<int> nn(scene_ids.size() * static_cast<size_t>(k), -1);
  std::vector<float> dist(scene_ids.size() * static_cast<size_t>(k), 0);
  if (options.exact) {
    ExactNearest(model, model_ids, scene, scene_ids, k, options.threads, &nn, &dist);
  } else {
    std::vector<float> data(model_ids.size() * dim), queries(scene_ids.size() * dim);
    for (size_t i = 0; i < model_ids.size(); ++i) {
      std::copy_n(model.values.col(model_ids[i]).data(), dim, data.data() + i * dim);
    }
    for (size_t i = 0; i < scene_ids.size(); ++i) {
      std::copy_n(scene.values.col(scene_ids[i]).data(), dim, queries.data() + i * dim);
    }
    flann::Matrix<float> data_m(data.data(), model_ids.size(), dim);
    flann::Matrix<float> query_m(queries.data(), scene_ids.size(), dim);
    flann::Matrix<int> nn_m(nn.data(), scene_ids.size(), static_cast<size_t>(k));
    flann::Matrix<float> dist_m(dist.data(), scene_ids.size(), static_cast<size_t>(k));
    flann::SearchParams params(options.checks);
    params.cores = ResolveThreads(options.threads, scene_ids.size());
    flann::seed_random(0);
    flann::Index<flann::L2<float>> index(data_m, flann::KDTreeIndexParams(4));
    index.buildIndex();
    index.knnSearch(query_m, nn_m, dist_m, static_cast<size_t>(k), params);
  }
  const double max_d2 = options.max_distance > 0 ? options.max_distance * options.max_distance
                                                 : std::numeric_limits<double>::infinity();
  const double ratio2 = options.ratio * options.ratio;
  for (size_t q = 0; q < scene_ids.size(); ++q) {
    const int best = nn[q * static_cast<size_t>(k)];
    const double d2 = dist[q * static_cast<size_t>(k)];  // FLANN's L2 is squared
    if (best < 0 || !(d2 <= max_d2)) continue;
    if (k == 2 && !(d2 < ratio2 * dist[q * 2 + 1])) continue;
    matches.push_back({model_ids[static_cast<size_t>(best)], scene_ids[q],
                       static_cast<float>(std::sqrt(d2))});
  }
  return matches;
}

}  // namespace percept::recognition3d
