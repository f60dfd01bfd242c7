#include "percept/recognition3d/recognizer.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <optional>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "percept/cloud/filter.h"
#include "percept/cloud/kdtree.h"
#include "percept/cloud/normals.h"
#include "percept/cloud/registration.h"
#include "percept/cloud/segment.h"
#include "percept/core/parallel.h"
#include "percept/core/strings.h"
#include "percept/geometry/similarity.h"

namespace percept::recognition3d {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

bool IsCancelled(const std::function<bool()>& cancelled) { return cancelled && cancelled(); }

// Of `order` (indices, best first), those whose pose (pose_of(i)) is not
// within max_rotation_deg and max_translation_fraction * diameter (at
// `centre`) of an earlier kept one; at most `cap` (0: no limit).
template <typename PoseOf>
std::vector<size_t> DistinctPoses(const std::vector<size_t>& order, const PoseOf& pose_of,
                                  double diameter, const Eigen::Vector3d& centre,
                                  double max_rotation_deg, double max_translation_fraction,
                                  size_t cap = 0) {
  std::vector<size_t> kept;
  for (size_t i : order) {
    bool duplicate = false;
    for (size_t k : kept) {
      if (IsCorrectPose(pose_of(i), pose_of(k), diameter, centre, max_rotation_deg,
                        max_translation_fraction)) {
        duplicate = true;
        break;
      }
    }
    if (!duplicate) kept.push_back(i);
    if (cap > 0 && kept.size() >= cap) break;
  }
  return kept;
}

// Everything Recognize derives from the models once: the resolved lengths.
struct Resolved {
  double diameter = 0;       // the largest model diameter
  double consensus = 0;
  double inlier = 0;
  double scene_keypoint_radius = 0;
  double max_descriptor_distance = 0;
};

// A correspondence between a model keypoint and a scene keypoint, with the
// positions (model local frame, scene local frame).
struct Corr {
  Eigen::Vector3d m, s;
  float distance = 0;
  // SHOT's local reference frames (world from local) of both keypoints,
  // for Hough voting; unset for the other descriptors.
  Eigen::Matrix3d frame_m = Eigen::Matrix3d::Zero(), frame_s = Eigen::Matrix3d::Zero();
};

// Geometric-consistency clusters (indices into corrs), largest first. Seeds
// are taken best descriptor distance first; a seed's cluster grows over the
// correspondences within a diameter of it, also best first. A seed that
// joined an earlier cluster starts none. Clusters are grown for a batch of
// seeds in parallel (a cluster does not depend on which seeds are used up)
// and then accepted in seed order: the result is that of one thread.
std::vector<std::vector<int>> GroupByConsistency(const std::vector<Corr>& corrs, double consensus,
                                                 double diameter, size_t min_size, int threads) {
  const size_t n = corrs.size();
  // Ranks: positions in the order of descriptor distance.
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return corrs[a].distance < corrs[b].distance; });
  Eigen::Matrix3Xd model_points(3, static_cast<Eigen::Index>(n));
  Eigen::Matrix3Xd scene_points(3, static_cast<Eigen::Index>(n));
  for (size_t r = 0; r < n; ++r) {
    model_points.col(static_cast<Eigen::Index>(r)) = corrs[static_cast<size_t>(order[r])].m;
    scene_points.col(static_cast<Eigen::Index>(r)) = corrs[static_cast<size_t>(order[r])].s;
  }
  const cloud::KdTree tree(scene_points);
  const int workers = ResolveThreads(threads, n);
  struct Scratch {
    std::vector<int> near;
    std::vector<double> d2;
    std::vector<uint64_t> bits;  // the near set by rank, visited in rank order
  };
  std::vector<Scratch> scratch(static_cast<size_t>(workers));
  for (Scratch& sc : scratch) sc.bits.assign((n + 63) / 64, 0);
  auto grow = [&](int seed, Scratch* sc, std::vector<int>* cluster) {
    // Only correspondences whose scene point lies within a diameter of the
    // seed's can belong to the same instance. A correspondence may join
    // several clusters (only seeds are used up): a wrong cluster grown first
    // must not rob the right one.
    tree.Radius(scene_points.col(seed), diameter, &sc->near, &sc->d2);
    size_t lo = sc->bits.size(), hi = 0;
    for (int c : sc->near) {
      const auto w = static_cast<size_t>(c) >> 6;
      sc->bits[w] |= uint64_t{1} << (c & 63);
      lo = std::min(lo, w);
      hi = std::max(hi, w + 1);
    }
    cluster->assign(1, seed);
    for (size_t w = lo; w < hi; ++w) {
      for (uint64_t b = sc->bits[w]; b != 0; b &= b - 1) {
        const int c = static_cast<int>(w * 64) + __builtin_ctzll(b);
        if (c == seed) continue;
        const Eigen::Vector3d mc = model_points.col(c), sc_ = scene_points.col(c);
        bool consistent = true;
        for (int j : *cluster) {
          if (std::abs((mc - model_points.col(j)).norm() - (sc_ - scene_points.col(j)).norm()) >=
              consensus) {
            consistent = false;
            break;
          }
        }
        if (consistent) cluster->push_back(c);
      }
      sc->bits[w] = 0;
    }
  };
  std::vector<char> taken(n, 0);
  std::vector<std::vector<int>> clusters;
  const size_t batch = 16 * static_cast<size_t>(workers);
  std::vector<int> seeds;
  std::vector<std::vector<int>> grown;
  for (size_t next = 0; next < n;) {
    seeds.clear();
    for (; next < n && seeds.size() < batch; ++next) {
      if (!taken[next]) seeds.push_back(static_cast<int>(next));
    }
    grown.resize(seeds.size());
    Status ignored = ParallelFor(seeds.size(), workers, [&](size_t i, int w) {
      grow(seeds[i], &scratch[static_cast<size_t>(w)], &grown[i]);
      return Status::Ok();
    });
    (void)ignored;
    for (size_t i = 0; i < seeds.size(); ++i) {
      if (taken[static_cast<size_t>(seeds[i])] || grown[i].size() < min_size) continue;
      for (int j : grown[i]) taken[static_cast<size_t>(j)] = 1;
      clusters.push_back(std::move(grown[i]));
    }
  }
  for (std::vector<int>& cluster : clusters) {
    for (int& j : cluster) j = order[static_cast<size_t>(j)];
  }
  std::stable_sort(clusters.begin(), clusters.end(),
                   [](const auto& a, const auto& b) { return a.size() > b.size(); });
  return clusters;
}

// Hough voting in the keypoints' local reference frames (Tombari & Di
// Stefano 2010): each correspondence carries the model's reference point
// (`reference`, model local), seen from the model keypoint's frame, over to
// the scene keypoint's frame, and votes for where that point lies in the
// scene. Votes fall into cells of `bin`; from the fullest cell down, the
// votes within `bin` of the mean vote of its 3 x 3 x 3 cells make a
// cluster (of at least min_size). Correspondences whose frames are not
// finite do not vote.
std::vector<std::vector<int>> GroupByHough(const std::vector<Corr>& corrs,
                                           const Eigen::Vector3d& reference, double bin,
                                           size_t min_size) {
  std::vector<Eigen::Vector3d> votes(corrs.size());
  std::unordered_map<int64_t, std::vector<int>> cells;
  auto key = [&](const Eigen::Vector3d& v, int dx, int dy, int dz) {
    const int64_t x = static_cast<int64_t>(std::floor(v.x() / bin)) + dx;
    const int64_t y = static_cast<int64_t>(std::floor(v.y() / bin)) + dy;
    const int64_t z = static_cast<int64_t>(std::floor(v.z() / bin)) + dz;
    return (x & 0x1fffff) | ((y & 0x1fffff) << 21) | ((z & 0x1fffff) << 42);
  };
  for (size_t i = 0; i < corrs.size(); ++i) {
    const Corr& c = corrs[i];
    if (!c.frame_m.allFinite() || !c.frame_s.allFinite() || c.frame_m.isZero() ||
        c.frame_s.isZero()) {
      continue;
    }
    votes[i] = c.s + c.frame_s * (c.frame_m.transpose() * (reference - c.m));
    cells[key(votes[i], 0, 0, 0)].push_back(static_cast<int>(i));
  }
  std::vector<std::pair<size_t, int64_t>> order;
  for (const auto& [k, members] : cells) order.emplace_back(members.size(), k);
  std::sort(order.begin(), order.end(), std::greater<>());
  std::vector<char> taken(corrs.size(), 0);
  std::vector<std::vector<int>> clusters;
  for (const auto& [count, k] : order) {
    const std::vector<int>& members = cells[k];
    if (taken[static_cast<size_t>(members.front())]) continue;
    const Eigen::Vector3d at = votes[static_cast<size_t>(members.front())];
    std::vector<int> around;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = cells.find(key(at, dx, dy, dz));
          if (it == cells.end()) continue;
          for (int i : it->second) {
            if (!taken[static_cast<size_t>(i)]) around.push_back(i);
          }
        }
      }
    }
    if (around.size() < min_size) continue;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int i : around) mean += votes[static_cast<size_t>(i)];
    mean /= static_cast<double>(around.size());
    std::vector<int> cluster;
    for (int i : around) {
      if ((votes[static_cast<size_t>(i)] - mean).norm() <= bin) cluster.push_back(i);
    }
    if (cluster.size() < min_size) continue;
    for (int i : cluster) taken[static_cast<size_t>(i)] = 1;
    clusters.push_back(std::move(cluster));
  }
  std::stable_sort(clusters.begin(), clusters.end(),
                   [](const auto& a, const auto& b) { return a.size() > b.size(); });
  return clusters;
}

// A spherical range image of the scene around the viewpoint: directions
// within 90 degrees of the scene's mean direction, on a grid of `step`
// radians (tangent of the angle to the forward axis), each cell keeping the
// nearest range.
class RangeImage {
 public:
  RangeImage(const Eigen::Matrix3Xd& points, const Eigen::Vector3d& viewpoint, double step)
      : viewpoint_(viewpoint), step_(step) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (Eigen::Index i = 0; i < points.cols(); ++i) {
      const Eigen::Vector3d d = points.col(i) - viewpoint;
      const double n = d.norm();
      if (n > 0) mean += d / n;
    }
    const Eigen::Vector3d forward = mean.norm() > 0 ? mean.normalized() : Eigen::Vector3d::UnitZ();
    frame_ = Eigen::Quaterniond::FromTwoVectors(forward, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    cells_.reserve(static_cast<size_t>(points.cols()));
    for (Eigen::Index i = 0; i < points.cols(); ++i) {
      int64_t key;
      double range;
      if (!Cell(points.col(i), &key, &range)) continue;
      auto [it, inserted] = cells_.try_emplace(key, static_cast<float>(range));
      if (!inserted) it->second = std::min(it->second, static_cast<float>(range));
    }
  }

  // The scene's nearest range in the direction of p (and its range); false
  // when no scene point lies in that cell or its four neighbours.
  bool SceneRange(const Eigen::Vector3d& p, double* scene_range, double* range) const {
    int64_t key;
    if (!Cell(p, &key, range)) return false;
    auto it = cells_.find(key);
    if (it != cells_.end()) {
      *scene_range = it->second;
      return true;
    }
    // Fill single-cell holes from the neighbours.
    double best = std::numeric_limits<double>::infinity();
    for (int64_t dk : {int64_t{1}, int64_t{-1}, kStride, -kStride}) {
      auto n = cells_.find(key + dk);
      if (n != cells_.end()) best = std::min(best, static_cast<double>(n->second));
    }
    if (!std::isfinite(best)) return false;
    *scene_range = best;
    return true;
  }

 private:
  static constexpr int64_t kStride = int64_t{1} << 32;

  bool Cell(const Eigen::Vector3d& p, int64_t* key, double* range) const {
    const Eigen::Vector3d d = frame_ * (p - viewpoint_);
    *range = d.norm();
    if (!(d.z() > 1e-9)) return false;
    const auto u = static_cast<int64_t>(std::floor(d.x() / d.z() / step_));
    const auto v = static_cast<int64_t>(std::floor(d.y() / d.z() / step_));
    *key = v * kStride + u;
    return true;
  }

  Eigen::Vector3d viewpoint_;
  double step_;
  Eigen::Matrix3d frame_;
  std::unordered_map<int64_t, float> cells_;
};

// The scene once prepared: local positions with normals, its tree, range image.
struct PreparedScene {
  PointSet cloud;
  cloud::KdTree tree;
  // The cloud voxel-downsampled to the model voxel: where keypoints and
  // descriptors are computed, at the models' density.
  PointSet surface;
  std::vector<int> keypoints;  // into surface
  Descriptors descriptors;
};

struct Hypothesis {
  Detection detection;
  std::vector<int> explained;  // scene indices, sorted
  std::vector<int> clutter;    // scene indices, sorted
};

// Verification terms of `pose` (model local -> scene local).
// Without a viewpoint (range == nullptr) a model point counts as facing when
// scene data lie within `cover` of it.
Hypothesis Verify(const Model& model, const Eigen::Matrix4d& pose, const PreparedScene& scene,
                  const RangeImage* range, const Eigen::Vector3d& viewpoint_local, double inlier,
                  double clutter_radius, double cover) {
  Hypothesis h;
  Verification& v = h.detection.verification;
  const Eigen::Matrix3d r = pose.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = pose.topRightCorner<3, 1>();
  const PointSet& surface = model.surface;
  // At most kVerifyPoints model points, evenly strided (the counts are
  // used as fractions; the explained scene points stay covered: strided
  // points are about inlier_distance apart).
  constexpr size_t kVerifyPoints = 4000;
  const size_t stride = std::max<size_t>(1, (surface.size() + kVerifyPoints - 1) / kVerifyPoints);
  v.model_points = (surface.size() + stride - 1) / stride;
  const double inlier2 = inlier * inlier;
  const double near2 = 9 * inlier2;
  const double search2 = range ? near2 : std::max(near2, cover * cover);
  double nn_sum = 0;
  size_t nn_count = 0;
  std::vector<int> idx;
  std::vector<double> d2;
  std::vector<int> explained, clutter;
  for (size_t i = 0; i < surface.size(); i += stride) {
    const auto c = static_cast<Eigen::Index>(i);
    const Eigen::Vector3d p = r * surface.positions.col(c) + t;
    double nn2 = 0;
    const int nn = scene.tree.Nearest(p, search2, &nn2);
    if (nn >= 0 && nn2 <= near2) {
      nn_sum += std::sqrt(nn2);
      ++nn_count;
    }
    if (nn >= 0 && nn2 <= inlier2) {
      scene.tree.Radius(p, inlier, &idx, &d2);
      explained.insert(explained.end(), idx.begin(), idx.end());
    }
    if (!range) {
      if (nn < 0) continue;  // no scene data near: not judged
      ++v.facing;
      ++(nn2 <= inlier2 ? v.supported : v.unseen);
      continue;
    }
    const Eigen::Vector3d n = r * surface.normals.col(c).cast<double>();
    if (!n.allFinite() || !(n.dot(viewpoint_local - p) > 0)) continue;
    ++v.facing;
    if (nn >= 0 && nn2 <= inlier2) {
      ++v.supported;
      continue;
    }
    double scene_range = 0, model_range = 0;
    if (!range->SceneRange(p, &scene_range, &model_range)) {
      ++v.unseen;
    } else if (scene_range < model_range - inlier) {
      ++v.occluded;
    } else if (scene_range > model_range + inlier) {
      ++v.violating;
    } else {
      ++v.unseen;  // the scene is at that range, but not here: a lateral miss
    }
  }
  const size_t judged = v.supported + v.violating + v.unseen;
  v.support = judged ? static_cast<double>(v.supported) / static_cast<double>(judged) : 0.0;
  v.violation = judged ? static_cast<double>(v.violating) / static_cast<double>(judged) : 0.0;
  v.mean_nn_distance = nn_count ? nn_sum / static_cast<double>(nn_count) : 0.0;
  std::sort(explained.begin(), explained.end());
  explained.erase(std::unique(explained.begin(), explained.end()), explained.end());
  // Smooth clutter (after Aldoma et al.): scene points within clutter_radius
  // of an explained point, on the same smooth surface (normals within 30
  // degrees, either side), that the hypothesis does not explain. A model
  // laid into a wall or a table explains part of it and leaves the rest of
  // that surface as clutter; a right pose leaves little.
  std::vector<char> is_explained(scene.cloud.size(), 0);
  for (int e : explained) is_explained[static_cast<size_t>(e)] = 1;
  std::vector<char> is_clutter(scene.cloud.size(), 0);
  constexpr float kSmoothCos = 0.866f;
  const size_t step = std::max<size_t>(1, explained.size() / 1000);
  for (size_t k = 0; k < explained.size(); k += step) {
    const int e = explained[k];
    const Eigen::Vector3f ne = scene.cloud.normals.col(e);
    scene.tree.Radius(scene.cloud.positions.col(e), clutter_radius, &idx, &d2);
    for (int q : idx) {
      if (is_explained[static_cast<size_t>(q)] || is_clutter[static_cast<size_t>(q)]) continue;
      if (std::abs(scene.cloud.normals.col(q).dot(ne)) > kSmoothCos) {
        is_clutter[static_cast<size_t>(q)] = 1;
        clutter.push_back(q);
      }
    }
  }
  std::sort(clutter.begin(), clutter.end());
  v.explained = explained.size();
  v.clutter = clutter.size();
  h.explained = std::move(explained);
  h.clutter = std::move(clutter);
  h.detection.score = v.facing ? static_cast<double>(v.supported) / static_cast<double>(v.facing) : 0.0;
  return h;
}

// Greedy global verification: the subset of `hyps` (indices) that lowers
// -explained + overlap_weight * twice-explained + clutter_weight * clutter.
std::vector<int> GlobalVerification(const std::vector<Hypothesis>& hyps, std::vector<int> candidates,
                                    size_t scene_points, double overlap_weight,
                                    double clutter_weight) {
  std::vector<int> explained_count(scene_points, 0);
  std::vector<int> clutter_count(scene_points, 0);
  // Cost change of adding (+1) or removing (-1) hypothesis h.
  auto delta = [&](const Hypothesis& h, int sign) {
    double d = 0;
    for (int s : h.explained) {
      const int before = explained_count[static_cast<size_t>(s)];
      const int after = before + sign;
      // -1 per point explained at least once, +overlap per extra explanation;
      // a clutter point of another hypothesis that h explains stops being clutter.
      d += -((after > 0) - (before > 0)) +
           overlap_weight * (std::max(0, after - 1) - std::max(0, before - 1));
      if (clutter_count[static_cast<size_t>(s)] > 0) {
        d += clutter_weight * clutter_count[static_cast<size_t>(s)] *
             (((after > 0) ? 0 : 1) - ((before > 0) ? 0 : 1));
      }
    }
    for (int s : h.clutter) {
      if (explained_count[static_cast<size_t>(s)] == 0) d += clutter_weight * sign;
    }
    return d;
  };
  auto apply = [&](const Hypothesis& h, int sign) {
    for (int s : h.explained) explained_count[static_cast<size_t>(s)] += sign;
    for (int s : h.clutter) clutter_count[static_cast<size_t>(s)] += sign;
  };
  std::stable_sort(candidates.begin(), candidates.end(), [&](int a, int b) {
    return hyps[static_cast<size_t>(a)].explained.size() > hyps[static_cast<size_t>(b)].explained.size();
  });
  std::vector<int> selected;
  for (int c : candidates) {
    if (delta(hyps[static_cast<size_t>(c)], +1) < 0) {
      apply(hyps[static_cast<size_t>(c)], +1);
      selected.push_back(c);
    }
  }
  bool changed = true;
  while (changed) {
    changed = false;
    for (size_t i = 0; i < selected.size(); ++i) {
      const Hypothesis& h = hyps[static_cast<size_t>(selected[i])];
      if (delta(h, -1) < 0) {
        apply(h, -1);
        selected.erase(selected.begin() + static_cast<std::ptrdiff_t>(i));
        changed = true;
        break;
      }
    }
  }
  return selected;
}


// ICP of the scene around `pose` (model local -> scene local) onto the
// model's surface, then the verification terms; the detection's pose in
// world coordinates. Shared by both strategies.
// With `segment` (the global strategy: the scene points of one cluster, in
// scene local coordinates) ICP aligns those, from coarse to fine (the pose
// may be some 20 degrees off); else the scene around the pose, within the
// consensus size of the posed model.
Hypothesis RefineAndVerify(const Model& model, int model_index, Eigen::Matrix4d pose,
                           const cloud::KdTree& model_tree, const PreparedScene& scene,
                           const RangeImage* range_image, const Eigen::Vector3d& viewpoint_local,
                           const Resolved& res, const RecognitionOptions& options,
                           const Eigen::Matrix3Xd* segment = nullptr) {
  const Eigen::Vector3d centroid_local = model.centroid - model.surface.origin;
  double icp_fitness = 0, icp_rmse = 0;
  // The scene points ICP aligns, and its coarse-to-fine levels.
  PointSet crop;
  std::vector<double> levels;
  if (options.refine_icp && segment != nullptr) {
    crop.positions = *segment;
    levels = {model.diameter / 10, model.diameter / 20, 0};
  } else if (options.refine_icp) {
    // The scene around the hypothesis (within a diameter of its centre).
    const Eigen::Vector3d centre =
        pose.topLeftCorner<3, 3>() * centroid_local + pose.topRightCorner<3, 1>();
    std::vector<int> ball, near;
    std::vector<double> d2;
    scene.tree.Radius(centre, model.diameter, &ball, &d2);
    // Of those, the ones within the consensus size of the posed model.
    const Eigen::Matrix3d rt = pose.topLeftCorner<3, 3>().transpose();
    const Eigen::Vector3d t = pose.topRightCorner<3, 1>();
    const double reach2 = res.consensus * res.consensus;
    // At most about 4000 of them (ICP needs no more; dense scans hold
    // tens of thousands within a diameter).
    const size_t crop_stride = std::max<size_t>(1, ball.size() / 4000);
    for (size_t b = 0; b < ball.size(); b += crop_stride) {
      const int q = ball[b];
      double nn2 = 0;
      if (model_tree.Nearest(rt * (scene.cloud.positions.col(q) - t), reach2, &nn2) >= 0) {
        near.push_back(q);
      }
    }
    crop.positions.resize(3, static_cast<Eigen::Index>(near.size()));
    for (size_t k = 0; k < near.size(); ++k) {
      crop.positions.col(static_cast<Eigen::Index>(k)) = scene.cloud.positions.col(near[k]);
    }
    levels = {res.consensus / 2, 0};
  }
  if (crop.positions.cols() >= 3) {
    // Scene onto model: every scene point of the instance has its
    // counterpart on the (complete) model, while the model's hidden side
    // has none in the scene and would pull a model-onto-scene ICP off;
    // Tukey's kernel drops the crop's background.
    PointSet target;
    target.positions = model.surface.positions;
    target.normals = model.surface.normals;
    cloud::IcpOptions io;
    io.method = cloud::IcpMethod::kPointToPlane;
    io.kernel = cloud::RobustKernel::kTukey;
    io.max_correspondence_distance = 2 * res.inlier;
    io.voxel_levels = levels;
    io.max_iterations = options.icp_iterations;
    io.min_fitness = 0;
    io.threads = 1;
    auto icp = cloud::Icp(crop, target, pose.inverse(), io);
    if (icp.ok()) {
      pose = icp->transformation.inverse();
      icp_fitness = icp->fitness;
      icp_rmse = icp->inlier_rmse;
    }
  }
  Hypothesis h = Verify(model, pose, scene, range_image, viewpoint_local, res.inlier,
                        model.diameter / 8, res.diameter / 10);
  Detection& d = h.detection;
  d.model = model.name;
  d.model_index = model_index;
  d.icp_fitness = icp_fitness;
  d.icp_rmse = icp_rmse;
  // World coordinates: p_scene_world = R (p_model_world - model origin)
  // + t + scene origin.
  d.pose = pose;
  d.pose.topRightCorner<3, 1>() +=
      scene.cloud.origin - pose.topLeftCorner<3, 3>() * model.surface.origin;
  d.passed = d.verification.support >= options.min_support &&
             d.verification.violation <= options.max_violation;
  return h;
}

// One hypothesis per instance: of `model_hyps` (those flagged in `ok`) whose
// poses agree (5 degrees, a tenth of the diameter), the best supported goes
// into `hyps`.
void AddDistinct(std::vector<Hypothesis>* model_hyps, const std::vector<char>& ok,
                 const Model& model, std::vector<Hypothesis>* hyps) {
  std::vector<size_t> order;
  for (size_t hi = 0; hi < model_hyps->size(); ++hi) {
    if (ok[hi]) order.push_back(hi);
  }
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return (*model_hyps)[a].detection.verification.supported >
           (*model_hyps)[b].detection.verification.supported;
  });
  for (size_t hi : DistinctPoses(
           order, [&](size_t i) -> const Eigen::Matrix4d& { return (*model_hyps)[i].detection.pose; },
           model.diameter, model.centroid, 5.0, 0.1)) {
    hyps->push_back(std::move((*model_hyps)[hi]));
  }
}

// A cluster's (or a view's) global descriptor, with its normals estimated
// here the same way for both (20 neighbours within 3 voxels, facing the
// viewpoint, in local coordinates): a scan's normals and a CAD model's exact
// ones would otherwise differ by the scan's noise.
StatusOr<GlobalDescriptors> DescribeGlobally(PointSet cloud, GlobalDescriptorType type,
                                           const Eigen::Vector3d& viewpoint, double voxel) {
  cloud::NormalOptions no;
  no.k = 20;
  no.radius = 3 * voxel;
  no.viewpoint = viewpoint + cloud.origin;
  no.threads = 1;
  PERCEPT_RETURN_IF_ERROR(cloud::EstimateNormals(&cloud, no));
  PointSet finite = cloud::RemoveNonFinite(cloud);
  return ComputeGlobalDescriptors(finite, type, viewpoint, voxel);
}

// The principal direction, in the plane spanned by e1 and e2, of `points`
// (columns) around `centre`: its angle from e1, and the ratio of the minor
// to the major spread (1: round).
std::pair<double, double> PrincipalAngle(const Eigen::Matrix3Xd& points, const Eigen::Vector3d& centre,
                                         const Eigen::Vector3d& e1, const Eigen::Vector3d& e2) {
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const Eigen::Vector3d d = points.col(i) - centre;
    const Eigen::Vector2d q(d.dot(e1), d.dot(e2));
    cov += q * q.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
  const Eigen::Vector2d major = eig.eigenvectors().col(1);
  const double ratio = eig.eigenvalues()(1) > 0 ? eig.eigenvalues()(0) / eig.eigenvalues()(1) : 1.0;
  return {std::atan2(major.y(), major.x()), ratio};
}

// The global strategy's hypotheses (see RecognitionOptions): TableTop
// clusters of the scene surface, their global descriptors against every
// model's views, poses from the nearest views, then RefineAndVerify.
Status GlobalHypotheses(const std::vector<Model>& models, const PreparedScene& scene,
                        const RangeImage* range_image, const Eigen::Vector3d& viewpoint_local,
                        const Resolved& res, const RecognitionOptions& options,
                        RecognitionResult* result, std::vector<Hypothesis>* hyps) {
  for (const Model& m : models) {
    if (m.views.empty() || m.view_descriptor != models[0].view_descriptor) {
      return InvalidArgument("recognition: model '" + m.name +
                             "' has no rendered views of the global descriptor (BuildModelViews)");
    }
  }
  const auto scene_start = Clock::now();
  const double voxel = models[0].options.voxel;
  cloud::TableTopOptions tt;
  tt.plane.distance = options.table_distance > 0 ? options.table_distance : 2 * voxel;
  tt.plane.seed = options.seed;
  tt.clusters.tolerance = options.cluster_tolerance > 0 ? options.cluster_tolerance : 2.5 * voxel;
  tt.clusters.min_size = 30;
  tt.min_height = tt.plane.distance;
  tt.max_height = 2 * res.diameter;
  tt.viewpoint = viewpoint_local + scene.surface.origin;
  tt.table_gap = std::max(tt.table_gap, 4 * tt.clusters.tolerance);
  PERCEPT_ASSIGN_OR_RETURN(const cloud::Segmentation seg, cloud::TableTop(scene.surface, tt));
  // Clusters that could be one of the models (not more than 1.5 diameters
  // across) and their descriptors.
  struct Cluster {
    PointSet cloud;
    Eigen::Vector3d centroid;
    GlobalDescriptors descriptors;  // a column each (CVFH: one per smooth region)
  };
  std::vector<Cluster> clusters;
  for (const std::vector<int>& object : seg.objects) {
    Cluster c;
    std::vector<bool> in_object(scene.surface.size(), false);
    for (int i : object) in_object[static_cast<size_t>(i)] = true;
    c.cloud = scene.surface.Select(in_object);  // the object's points, in index order
    if (CloudDiameter(c.cloud) > 1.5 * res.diameter) continue;
    StatusOr<GlobalDescriptors> d =
        DescribeGlobally(c.cloud, models[0].view_descriptor, viewpoint_local, voxel);
    if (!d.ok()) continue;
    c.centroid = c.cloud.positions.rowwise().mean();
    c.descriptors = std::move(d).value();
    clusters.push_back(std::move(c));
  }
  result->scene_clusters = clusters.size();
  result->time_scene_s += Seconds(scene_start);

  for (size_t mi = 0; mi < models.size(); ++mi) {
    const Model& model = models[mi];
    const auto match_start = Clock::now();
    // Per cluster, the nearest valid views (L1 between the histograms; with
    // several descriptors per view or cluster, the closest pair).
    struct Candidate {
      size_t cluster;
      size_t view;
      double distance;
      Eigen::Matrix4d pose;  // model local -> scene local
    };
    std::vector<Candidate> candidates;
    // Each view's points and centroid, made when a cluster first needs them.
    std::vector<PointSet> view_clouds(model.views.size());
    std::vector<Eigen::Vector3d> view_centroids(model.views.size());
    for (size_t ci = 0; ci < clusters.size(); ++ci) {
      std::vector<double> best(model.views.size(), std::numeric_limits<double>::infinity());
      // Per view, its closest pair: (cluster column, view column).
      std::vector<std::pair<Eigen::Index, Eigen::Index>> pair(model.views.size(), {0, 0});
      const GlobalDescriptors& mine = clusters[ci].descriptors;
      for (Eigen::Index col = 0; col < model.view_descriptors.cols(); ++col) {
        const auto v = static_cast<size_t>(model.view_descriptor_view[static_cast<size_t>(col)]);
        for (Eigen::Index j = 0; j < mine.values.cols(); ++j) {
          const double d = (model.view_descriptors.col(col) - mine.values.col(j)).lpNorm<1>();
          if (d < best[v]) {
            best[v] = d;
            pair[v] = {j, col};
          }
        }
      }
      std::vector<std::pair<double, size_t>> nearest;
      for (size_t v = 0; v < model.views.size(); ++v) {
        if (model.view_valid[v] && std::isfinite(best[v])) nearest.emplace_back(best[v], v);
      }
      const size_t k = std::min<size_t>(nearest.size(), static_cast<size_t>(options.global_candidates));
      std::partial_sort(nearest.begin(), nearest.begin() + static_cast<std::ptrdiff_t>(k), nearest.end());
      for (size_t n = 0; n < k; ++n) {
        const size_t v = nearest[n].second;
        const ModelView& view = model.views[v];
        if (view_clouds[v].empty()) {
          view_clouds[v] = ViewCloud(model.surface, view);
          view_centroids[v] = view_clouds[v].positions.rowwise().mean();
        }
        const PointSet& posed = view_clouds[v];
        const Eigen::Vector3d& view_centroid = view_centroids[v];
        // The view's rotation turned from its line of sight onto the
        // cluster's.
        const Eigen::Matrix3d rv = view.cam_from_model.topLeftCorner<3, 3>();
        const Eigen::Vector3d sight_view =
            (rv * (view_centroid - view.camera)).normalized();
        const Eigen::Vector3d sight = (clusters[ci].centroid - viewpoint_local).normalized();
        const Eigen::Matrix3d r0 = Eigen::Quaterniond::FromTwoVectors(sight_view, sight).toRotationMatrix() * rv;
        // The roll about the line of sight from the principal axes.
        const Eigen::Vector3d e1 = sight.unitOrthogonal(), e2 = sight.cross(e1);
        const Eigen::Matrix3Xd turned = r0 * posed.positions;
        const auto [view_angle, view_round] = PrincipalAngle(turned, r0 * view_centroid, e1, e2);
        const auto [scene_angle, scene_round] =
            PrincipalAngle(clusters[ci].cloud.positions, clusters[ci].centroid, e1, e2);
        std::vector<double> rolls;
        if (std::max(view_round, scene_round) > 0.8) {
          for (int r = 0; r < 8; ++r) rolls.push_back(r * M_PI / 4);
        } else {
          rolls = {scene_angle - view_angle, scene_angle - view_angle + M_PI};
        }
        for (double roll : rolls) {
          const Eigen::Matrix3d r = Eigen::AngleAxisd(roll, sight).toRotationMatrix() * r0;
          Candidate c{ci, nearest[n].second, nearest[n].first, Eigen::Matrix4d::Identity()};
          c.pose.topLeftCorner<3, 3>() = r;
          c.pose.topRightCorner<3, 1>() = clusters[ci].centroid - r * view_centroid;
          candidates.push_back(c);
        }
        if (model.view_descriptor != GlobalDescriptorType::kCvfh) continue;
        // CVFH: also the pose of the matched regions, which stays right when
        // occlusion moves the cluster's centroid: the line of sight to the
        // view's region onto the line of sight to the cluster's, and its
        // normal onto theirs (8 rolls about the line of sight when a normal
        // runs within 15 degrees of it).
        const auto [j, col] = pair[v];
        const Eigen::Vector3d cm = model.view_descriptor_centroids.col(col).cast<double>();
        const Eigen::Vector3d nm = model.view_descriptor_normals.col(col).cast<double>();
        const Eigen::Vector3d cs = mine.centroids.col(j).cast<double>();
        const Eigen::Vector3d ns = mine.normals.col(j).cast<double>();
        const Eigen::Vector3d sm = (cm - view.camera).normalized();
        const Eigen::Vector3d ss = (cs - viewpoint_local).normalized();
        const Eigen::Vector3d pm = nm - nm.dot(sm) * sm, ps = ns - ns.dot(ss) * ss;
        std::vector<Eigen::Matrix3d> turns;
        constexpr double kMinSine = 0.26;
        if (pm.norm() > kMinSine && ps.norm() > kMinSine) {
          Eigen::Matrix3d a, b;
          a << sm, pm.normalized(), sm.cross(pm.normalized());
          b << ss, ps.normalized(), ss.cross(ps.normalized());
          turns.push_back(b * a.transpose());
        } else {
          const Eigen::Matrix3d base = Eigen::Quaterniond::FromTwoVectors(sm, ss).toRotationMatrix();
          for (int r = 0; r < 8; ++r) {
            turns.push_back(Eigen::AngleAxisd(r * M_PI / 4, ss).toRotationMatrix() * base);
          }
        }
        for (const Eigen::Matrix3d& r : turns) {
          Candidate c{ci, v, nearest[n].first, Eigen::Matrix4d::Identity()};
          c.pose.topLeftCorner<3, 3>() = r;
          c.pose.topRightCorner<3, 1>() = cs - r * cm;
          candidates.push_back(c);
        }
      }
    }
    result->correspondences.push_back(candidates.size());
    result->time_match_s += Seconds(match_start);

    const auto hyp_start = Clock::now();
    const cloud::KdTree model_tree(model.surface.positions);
    std::vector<Hypothesis> model_hyps(candidates.size());
    std::vector<char> ok(candidates.size(), 0);
    const int workers = ResolveThreads(options.threads, candidates.size());
    PERCEPT_RETURN_IF_ERROR(ParallelFor(candidates.size(), workers, [&](size_t i, int) {
      if (IsCancelled(options.cancelled)) return Cancelled("recognition cancelled");
      const Candidate& c = candidates[i];
      Hypothesis h = RefineAndVerify(model, static_cast<int>(mi), c.pose, model_tree, scene,
                                     range_image, viewpoint_local, res, options,
                                     &clusters[c.cluster].cloud.positions);
      h.detection.correspondences = static_cast<size_t>(clusters[c.cluster].cloud.size());
      h.detection.view = static_cast<int>(c.view);
      h.detection.descriptor_distance = c.distance;
      model_hyps[i] = std::move(h);
      ok[i] = 1;
      return Status::Ok();
    }));
    AddDistinct(&model_hyps, ok, model, hyps);
    result->time_hypotheses_s += Seconds(hyp_start);
  }
  return Status::Ok();
}

// Flips each normal to point away from the centroid of the points around it
// (the 3 x 3 x 3 cells of size `cell` around its own): outward on objects.
void OrientOutward(PointSet* cloud, double cell) {
  struct Sum {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    double n = 0;
  };
  std::unordered_map<int64_t, Sum> cells;
  auto key = [&](const Eigen::Vector3d& p, int dx, int dy, int dz) {
    const int64_t x = static_cast<int64_t>(std::floor(p.x() / cell)) + dx;
    const int64_t y = static_cast<int64_t>(std::floor(p.y() / cell)) + dy;
    const int64_t z = static_cast<int64_t>(std::floor(p.z() / cell)) + dz;
    return (x & 0x1FFFFF) | ((y & 0x1FFFFF) << 21) | ((z & 0x1FFFFF) << 42);
  };
  for (Eigen::Index i = 0; i < cloud->positions.cols(); ++i) {
    Sum& s = cells[key(cloud->positions.col(i), 0, 0, 0)];
    s.p += cloud->positions.col(i);
    s.n += 1;
  }
  for (Eigen::Index i = 0; i < cloud->positions.cols(); ++i) {
    const Eigen::Vector3d p = cloud->positions.col(i);
    Sum total;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = cells.find(key(p, dx, dy, dz));
          if (it == cells.end()) continue;
          total.p += it->second.p;
          total.n += it->second.n;
        }
      }
    }
    const Eigen::Vector3d centroid = total.p / total.n;
    if (cloud->normals.col(i).cast<double>().dot(p - centroid) < 0) cloud->normals.col(i) *= -1.0f;
  }
}

// InvalidArgument unless `v` is a finite length >= 0 (what 0 means is the
// option's own).
Status CheckLength(const char* who, const char* name, double v) {
  if (!(v >= 0) || !std::isfinite(v)) {
    return InvalidArgument(std::string(who) + ": " + name +
                           " must be a finite length >= 0 (metres), got " +
                           FormatNumber(v));
  }
  return Status::Ok();
}

}  // namespace

Status ModelOptions::Check() const {
  auto length = [](const char* name, double v) { return CheckLength("model", name, v); };
  PERCEPT_RETURN_IF_ERROR(length("voxel", voxel));
  PERCEPT_RETURN_IF_ERROR(length("keypoint_radius", keypoint_radius));
  PERCEPT_RETURN_IF_ERROR(length("descriptor_radius", descriptor_radius));
  if (!(min_surface_variation >= 0 && min_surface_variation < 1.0 / 3)) {
    return InvalidArgument("model: min_surface_variation must be in [0, 1/3), got " +
                           FormatNumber(min_surface_variation));
  }
  if (normal_neighbors < 3) {
    return InvalidArgument("model: normal_neighbors must be >= 3, got " +
                           std::to_string(normal_neighbors));
  }
  if (threads < 0) return InvalidArgument("model: threads must be >= 0 (0 = all cores)");
  return Status::Ok();
}

Status RecognitionOptions::Check() const {
  auto length = [](const char* name, double v) { return CheckLength("recognition", name, v); };
  PERCEPT_RETURN_IF_ERROR(length("scene_voxel", scene_voxel));
  PERCEPT_RETURN_IF_ERROR(length("scene_keypoint_radius", scene_keypoint_radius));
  PERCEPT_RETURN_IF_ERROR(length("consensus_size", consensus_size));
  PERCEPT_RETURN_IF_ERROR(length("inlier_distance", inlier_distance));
  PERCEPT_RETURN_IF_ERROR(matching.Check());
  if (normal_neighbors < 3) {
    return InvalidArgument("recognition: normal_neighbors must be >= 3, got " +
                           std::to_string(normal_neighbors));
  }
  if (viewpoint && !viewpoint->allFinite()) {
    return InvalidArgument("recognition: the viewpoint must be finite");
  }
  if (min_cluster_size < 3) {
    return InvalidArgument("recognition: min_cluster_size must be >= 3 (a rigid pose needs 3), got " +
                           std::to_string(min_cluster_size));
  }
  if (max_hypotheses_per_model < 1) {
    return InvalidArgument("recognition: max_hypotheses_per_model must be >= 1");
  }
  if (icp_iterations < 1) return InvalidArgument("recognition: icp_iterations must be >= 1");
  if (!(min_support >= 0 && min_support <= 1) || !(max_violation >= 0 && max_violation <= 1)) {
    return InvalidArgument("recognition: min_support and max_violation must be in [0, 1], got " +
                           FormatNumber(min_support) + " and " + FormatNumber(max_violation));
  }
  if (!(overlap_weight >= 0) || !(clutter_weight >= 0) || !std::isfinite(overlap_weight) ||
      !std::isfinite(clutter_weight)) {
    return InvalidArgument("recognition: overlap_weight and clutter_weight must be finite and >= 0");
  }
  if (threads < 0) return InvalidArgument("recognition: threads must be >= 0 (0 = all cores)");
  PERCEPT_RETURN_IF_ERROR(length("table_distance", table_distance));
  PERCEPT_RETURN_IF_ERROR(length("cluster_tolerance", cluster_tolerance));
  if (global_candidates < 1) return InvalidArgument("recognition: global_candidates must be >= 1");
  if (strategy == Strategy::kGlobal && !viewpoint) {
    return InvalidArgument(
        "recognition: the global strategy needs the sensor's viewpoint (its views are what a "
        "sensor sees); give it, or use the local strategy");
  }
  return Status::Ok();
}

double CloudDiameter(const PointSet& cloud) {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  size_t n = 0;
  for (Eigen::Index i = 0; i < cloud.positions.cols(); ++i) {
    if (!cloud.positions.col(i).allFinite()) continue;
    centroid += cloud.positions.col(i);
    ++n;
  }
  if (n < 2) return 0;
  centroid /= static_cast<double>(n);
  auto farthest = [&](const Eigen::Vector3d& from, double* dist) {
    Eigen::Index best = -1;
    double best_d = -1;
    for (Eigen::Index i = 0; i < cloud.positions.cols(); ++i) {
      if (!cloud.positions.col(i).allFinite()) continue;
      const double d = (cloud.positions.col(i) - from).squaredNorm();
      if (d > best_d) {
        best_d = d;
        best = i;
      }
    }
    *dist = std::sqrt(best_d);
    return best;
  };
  double d = 0;
  const Eigen::Index a = farthest(centroid, &d);
  farthest(cloud.positions.col(a), &d);
  return d;
}

StatusOr<Model> BuildModel(const std::string& name, const PointSet& points,
                           const ModelOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  PERCEPT_RETURN_IF_ERROR(points.Check());
  const PointSet finite = cloud::RemoveNonFinite(points);
  if (finite.size() < 10) {
    return FailedPrecondition("model '" + name + "': " + std::to_string(finite.size()) +
                              " finite points; a model needs at least 10");
  }
  Model model;
  model.name = name;
  model.diameter = CloudDiameter(finite);
  if (!(model.diameter > 0)) {
    return FailedPrecondition("model '" + name + "': all points coincide (diameter 0)");
  }
  ModelOptions& o = model.options;
  o = options;
  const double d = model.diameter;
  if (o.voxel == 0) o.voxel = d / 100;
  if (o.keypoint_radius == 0) o.keypoint_radius = d / 20;
  if (o.descriptor_radius == 0) o.descriptor_radius = d / 5;
  PERCEPT_ASSIGN_OR_RETURN(model.surface, cloud::VoxelDownsample(finite, o.voxel));
  model.centroid = Eigen::Vector3d(model.surface.positions.rowwise().mean()) + model.surface.origin;
  if (!model.surface.HasNormals()) {
    const Eigen::Vector3d centroid = model.surface.positions.rowwise().mean();
    cloud::NormalOptions no;
    no.k = o.normal_neighbors;
    no.viewpoint = centroid + model.surface.origin;
    no.threads = o.threads;
    PERCEPT_RETURN_IF_ERROR(cloud::EstimateNormals(&model.surface, no));
    model.surface.normals *= -1.0f;  // away from the centroid
  }
  KeypointOptions ko;
  ko.method = o.keypoints;
  ko.radius = o.keypoint_radius;
  ko.threads = o.threads;
  PERCEPT_ASSIGN_OR_RETURN(model.keypoints, DetectKeypoints(model.surface, ko));
  PERCEPT_ASSIGN_OR_RETURN(model.keypoints,
                           DropFlatKeypoints(model.surface, model.keypoints, o.descriptor_radius / 2,
                                             o.min_surface_variation, o.threads));
  DescriptorOptions dop;
  dop.type = o.descriptor;
  dop.radius = o.descriptor_radius;
  dop.threads = o.threads;
  PERCEPT_ASSIGN_OR_RETURN(model.descriptors,
                           ComputeDescriptors(model.surface, model.keypoints, dop));
  if (model.descriptors.NumValid() < 3) {
    return FailedPrecondition(
        "model '" + name + "': only " + std::to_string(model.descriptors.NumValid()) + " of " +
        std::to_string(model.keypoints.size()) + " keypoints have a valid " +
        DescriptorTypeName(o.descriptor) + " descriptor: the model (" +
        std::to_string(model.surface.size()) + " points after voxel " + FormatNumber(o.voxel) +
        " m, diameter " + FormatNumber(d) + " m) has fewer points than the descriptor radius " +
        FormatNumber(o.descriptor_radius) + " m needs (at least " +
        std::to_string(dop.min_neighbors) + " within it at 3 keypoints)");
  }
  return model;
}

Status BuildModelViews(Model* model, const ViewOptions& views, GlobalDescriptorType type,
                       int threads) {
  // Built aside and moved in at the end: a failure leaves the model as it was.
  const Eigen::Vector3d centroid_local = model->centroid - model->surface.origin;
  PERCEPT_ASSIGN_OR_RETURN(std::vector<ModelView> rendered,
                           RenderViews(model->surface, centroid_local, model->diameter, views));
  const size_t n = rendered.size();
  std::vector<char> valid(n, 0);
  std::vector<GlobalDescriptors> per_view(n);
  PERCEPT_RETURN_IF_ERROR(ParallelFor(n, ResolveThreads(threads, n), [&](size_t v, int) {
    const ModelView& view = rendered[v];
    StatusOr<GlobalDescriptors> d =
        DescribeGlobally(ViewCloud(model->surface, view), type, view.camera, model->options.voxel);
    if (d.ok() && d->values.cols() > 0) {
      per_view[v] = std::move(d).value();
      valid[v] = 1;
    }
    return Status::Ok();
  }));
  Eigen::Index columns = 0;
  for (const GlobalDescriptors& d : per_view) columns += d.values.cols();
  if (columns == 0) {
    return FailedPrecondition("model '" + model->name + "': none of its " + std::to_string(n) +
                              " views could be described (too few points per view?)");
  }
  model->view_descriptors.setZero(GlobalDescriptorSize(type), columns);
  model->view_descriptor_centroids.setZero(3, columns);
  model->view_descriptor_normals.setZero(3, columns);
  model->view_descriptor_view.clear();
  for (size_t v = 0; v < n; ++v) {
    for (Eigen::Index j = 0; j < per_view[v].values.cols(); ++j) {
      const auto col = static_cast<Eigen::Index>(model->view_descriptor_view.size());
      model->view_descriptors.col(col) = per_view[v].values.col(j);
      model->view_descriptor_centroids.col(col) = per_view[v].centroids.col(j);
      model->view_descriptor_normals.col(col) = per_view[v].normals.col(j);
      model->view_descriptor_view.push_back(static_cast<int>(v));
    }
  }
  model->views = std::move(rendered);
  model->view_valid = std::move(valid);
  model->view_options = views;
  model->view_descriptor = type;
  return Status::Ok();
}

double CentreError(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth,
                   const Eigen::Vector3d& centre) {
  const Eigen::Vector4d c(centre.x(), centre.y(), centre.z(), 1.0);
  return (estimate * c - truth * c).head<3>().norm();
}

bool IsCorrectPose(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth, double diameter,
                   const Eigen::Vector3d& centre, double max_rotation_deg,
                   double max_translation_fraction) {
  return cloud::RotationErrorDeg(estimate, truth) < max_rotation_deg &&
         CentreError(estimate, truth, centre) < max_translation_fraction * diameter;
}

StatusOr<RecognitionResult> Recognize(const PointSet& scene_in, const std::vector<Model>& models,
                                      const RecognitionOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  const auto start = Clock::now();
  if (models.empty()) return InvalidArgument("recognition: no models given");
  for (const Model& m : models) {
    if (m.descriptors.type != models[0].descriptors.type ||
        m.options.descriptor_radius != models[0].options.descriptor_radius) {
      return InvalidArgument("recognition: models '" + models[0].name + "' and '" + m.name +
                             "' were built with different descriptors (" +
                             DescriptorTypeName(models[0].descriptors.type) + " r=" +
                             FormatNumber(models[0].options.descriptor_radius) + " against " +
                             DescriptorTypeName(m.descriptors.type) + " r=" +
                             FormatNumber(m.options.descriptor_radius) + ")");
    }
  }
  if (options.grouping == RecognitionOptions::Grouping::kHough &&
      options.strategy == RecognitionOptions::Strategy::kLocal &&
      models[0].descriptors.type != DescriptorType::kShot) {
    return InvalidArgument(std::string("recognition: Hough grouping votes in SHOT's local "
                                       "reference frames; the models use ") +
                           DescriptorTypeName(models[0].descriptors.type) +
                           " (use geometric-consistency grouping, or SHOT)");
  }
  RecognitionResult result;
  PERCEPT_RETURN_IF_ERROR(scene_in.Check());
  PointSet scene_cloud = cloud::RemoveNonFinite(scene_in);
  if (scene_cloud.empty()) {
    return FailedPrecondition("recognition: the scene is empty (" + std::to_string(scene_in.size()) +
                              " points, none finite)");
  }
  // The scene at the model voxel by default: everything after (normals,
  // descriptors, ICP, verification) works at the models' density, which
  // is also the cheaper one for dense scans.
  const double scene_voxel = options.scene_voxel > 0 ? options.scene_voxel : models[0].options.voxel;
  PERCEPT_ASSIGN_OR_RETURN(scene_cloud, cloud::VoxelDownsample(scene_cloud, scene_voxel));
  result.scene_points = scene_cloud.size();

  Resolved res;
  for (const Model& m : models) res.diameter = std::max(res.diameter, m.diameter);
  res.consensus = options.consensus_size > 0 ? options.consensus_size : res.diameter / 20;
  res.inlier = options.inlier_distance > 0 ? options.inlier_distance : 2 * models[0].options.voxel;
  res.scene_keypoint_radius = options.scene_keypoint_radius > 0 ? options.scene_keypoint_radius
                                                                : models[0].options.keypoint_radius;
  res.max_descriptor_distance = options.matching.max_distance;
  if (res.max_descriptor_distance == 0 && models[0].descriptors.type == DescriptorType::kShot) {
    // PCL's tutorial keeps squared distances below 0.25 (0.5), which on
    // scans against CAD models leaves too few right correspondences: 0.9
    // was measured best on the synthetic bunny scenes (0.5: recall 0.35).
    res.max_descriptor_distance = 0.9;
  }

  // Units: a scene whose extent is far from the models' size.
  {
    const Eigen::Vector3d lo = scene_cloud.positions.rowwise().minCoeff();
    const Eigen::Vector3d hi = scene_cloud.positions.rowwise().maxCoeff();
    const double extent = (hi - lo).norm();
    if (extent > 300 * res.diameter || extent < res.diameter / 30) {
      result.warnings.push_back(
          "the scene's extent (" + FormatNumber(extent) + ") is " +
          FormatNumber(extent / res.diameter) + " times the largest model diameter (" +
          FormatNumber(res.diameter) + "): are scene and models in the same units?");
    }
  }

  // The scene: normals, keypoints, descriptors.
  const auto scene_start = Clock::now();
  PreparedScene scene;
  scene.cloud = std::move(scene_cloud);
  const Eigen::Vector3d viewpoint_local =
      options.viewpoint ? Eigen::Vector3d(*options.viewpoint - scene.cloud.origin)
                        : Eigen::Vector3d::Zero();
  {
    cloud::NormalOptions no;
    no.k = options.normal_neighbors;
    no.viewpoint = options.viewpoint;
    no.threads = options.threads;
    PERCEPT_RETURN_IF_ERROR(cloud::EstimateNormals(&scene.cloud, no));
    if (!options.viewpoint) OrientOutward(&scene.cloud, res.diameter / 4);
  }
  scene.tree = cloud::KdTree(scene.cloud.positions, 12, options.threads);
  KeypointOptions ko;
  ko.method = models[0].options.keypoints;
  ko.radius = res.scene_keypoint_radius;
  ko.threads = options.threads;
  // Descriptors see the scene at the models' density: the scene downsampled
  // to the model voxel (a dense scan would cost more and describe another
  // sampling than the model's).
  if (scene_voxel == models[0].options.voxel) {
    scene.surface = scene.cloud;
  } else {
    PERCEPT_ASSIGN_OR_RETURN(scene.surface,
                             cloud::VoxelDownsample(scene.cloud, models[0].options.voxel));
  }
  const bool global = options.strategy == RecognitionOptions::Strategy::kGlobal;
  if (!global) {
    PERCEPT_ASSIGN_OR_RETURN(scene.keypoints, DetectKeypoints(scene.surface, ko));
    PERCEPT_ASSIGN_OR_RETURN(
        scene.keypoints,
        DropFlatKeypoints(scene.surface, scene.keypoints, models[0].options.descriptor_radius / 2,
                          models[0].options.min_surface_variation, options.threads));
    DescriptorOptions dop;
    dop.type = models[0].descriptors.type;
    dop.radius = models[0].options.descriptor_radius;
    dop.threads = options.threads;
    PERCEPT_ASSIGN_OR_RETURN(scene.descriptors,
                             ComputeDescriptors(scene.surface, scene.keypoints, dop));
  }
  result.scene_keypoints = scene.keypoints.size();
  result.scene_descriptors = scene.descriptors.NumValid();
  result.time_scene_s = Seconds(scene_start);
  if (IsCancelled(options.cancelled)) return Cancelled("recognition cancelled");

  // The median range sets the angular step of the range image: two model
  // voxels at that range.
  std::vector<double> ranges;
  for (size_t i = 0; i < scene.cloud.size(); i += std::max<size_t>(1, scene.cloud.size() / 4096)) {
    ranges.push_back((scene.cloud.positions.col(static_cast<Eigen::Index>(i)) - viewpoint_local).norm());
  }
  std::nth_element(ranges.begin(), ranges.begin() + static_cast<std::ptrdiff_t>(ranges.size() / 2),
                   ranges.end());
  const double median_range = std::max(ranges[ranges.size() / 2], 1e-9);
  std::optional<RangeImage> range_image;
  if (options.viewpoint) {
    range_image.emplace(scene.cloud.positions, viewpoint_local,
                        2 * models[0].options.voxel / median_range);
  }

  std::vector<Hypothesis> hyps;
  if (global) {
    PERCEPT_RETURN_IF_ERROR(GlobalHypotheses(models, scene, range_image ? &*range_image : nullptr,
                                             viewpoint_local, res, options, &result, &hyps));
  } else {
    for (size_t mi = 0; mi < models.size(); ++mi) {
      const Model& model = models[mi];
      const auto match_start = Clock::now();
      MatchOptions mo = options.matching;
      mo.max_distance = res.max_descriptor_distance;
      mo.threads = options.threads;
      PERCEPT_ASSIGN_OR_RETURN(std::vector<DescriptorMatch> matches,
                               MatchDescriptors(model.descriptors, scene.descriptors, mo));
      result.correspondences.push_back(matches.size());
      result.time_match_s += Seconds(match_start);

      const auto hyp_start = Clock::now();
      std::vector<Corr> corrs;
      corrs.reserve(matches.size());
      const bool hough = options.grouping == RecognitionOptions::Grouping::kHough;
      for (const DescriptorMatch& m : matches) {
        Corr c{model.surface.positions.col(model.keypoints[static_cast<size_t>(m.model)]),
               scene.surface.positions.col(scene.keypoints[static_cast<size_t>(m.scene)]),
               m.distance};
        if (hough) {
          c.frame_m = Eigen::Map<const Eigen::Matrix3f>(model.descriptors.frames.col(m.model).data())
                          .cast<double>();
          c.frame_s = Eigen::Map<const Eigen::Matrix3f>(scene.descriptors.frames.col(m.scene).data())
                          .cast<double>();
        }
        corrs.push_back(c);
      }
      const cloud::KdTree model_tree(model.surface.positions);
      const size_t min_size = static_cast<size_t>(options.min_cluster_size);
      std::vector<std::vector<int>> clusters =
          hough ? GroupByHough(corrs, model.centroid - model.surface.origin, 2 * res.consensus, min_size)
                : GroupByConsistency(corrs, res.consensus, model.diameter, min_size, options.threads);
      // Rigid fits of every cluster (cheap: clusters are small): Umeyama in
      // our RANSAC at the consensus size. Clusters whose fit keeps fewer than
      // min_cluster_size inliers are dropped; the max_hypotheses_per_model
      // with the most inliers go on to ICP and verification.
      struct Fit {
        Eigen::Matrix4d pose;
        size_t inliers = 0;
        size_t size = 0;
      };
      std::vector<Fit> fits(clusters.size());
      const int workers = ResolveThreads(options.threads, clusters.size());
      PERCEPT_RETURN_IF_ERROR(ParallelFor(clusters.size(), workers, [&](size_t ci, int) {
        const std::vector<int>& cluster = clusters[ci];
        std::vector<Eigen::Vector3d> src, dst;
        for (int c : cluster) {
          src.push_back(corrs[static_cast<size_t>(c)].m);
          dst.push_back(corrs[static_cast<size_t>(c)].s);
        }
        geometry::RobustSim3Options ro;
        ro.max_error = res.consensus;
        ro.estimate_scale = false;
        ro.ransac.seed = options.seed + ci;
        ro.ransac.max_iterations = 2000;
        auto fit = geometry::EstimateSim3Robust(src, dst, ro);
        if (!fit.ok()) return Status::Ok();
        fits[ci].pose = fit->sim3.Matrix();  // scale 1: rigid
        fits[ci].inliers = fit->num_inliers;
        fits[ci].size = cluster.size();
        return Status::Ok();
      }));
      std::vector<size_t> ranked;
      for (size_t ci = 0; ci < fits.size(); ++ci) {
        if (fits[ci].inliers >= static_cast<size_t>(options.min_cluster_size)) ranked.push_back(ci);
      }
      // A quick pre-verification ranks them: on about 256 model points, the
      // verification's own evidence -- +1 per point with a scene point within
      // the inlier distance, -1 per point the sensor sees through.
      std::vector<double> quick(fits.size(), 0);
      {
        const size_t stride = std::max<size_t>(1, model.surface.size() / 256);
        const double inlier2 = res.inlier * res.inlier;
        PERCEPT_RETURN_IF_ERROR(ParallelFor(ranked.size(), workers, [&](size_t r, int) {
          const Fit& f = fits[ranked[r]];
          const Eigen::Matrix3d rot = f.pose.topLeftCorner<3, 3>();
          const Eigen::Vector3d t = f.pose.topRightCorner<3, 1>();
          double score = 0;
          for (size_t i = 0; i < model.surface.size(); i += stride) {
            const Eigen::Vector3d p = rot * model.surface.positions.col(static_cast<Eigen::Index>(i)) + t;
            double nn2 = 0;
            if (scene.tree.Nearest(p, inlier2, &nn2) >= 0) {
              score += 1;
              continue;
            }
            double scene_range = 0, model_range = 0;
            if (range_image && range_image->SceneRange(p, &scene_range, &model_range) &&
                scene_range > model_range + res.inlier) {
              const Eigen::Vector3d n =
                  rot * model.surface.normals.col(static_cast<Eigen::Index>(i)).cast<double>();
              if (n.dot(viewpoint_local - p) > 0) score -= 1;
            }
          }
          quick[ranked[r]] = score;
          return Status::Ok();
        }));
      }
      std::stable_sort(ranked.begin(), ranked.end(),
                       [&](size_t a, size_t b) { return quick[a] > quick[b]; });
      // Fits of one instance (within 10 degrees and a fifth of the diameter
      // of a better-ranked one) would converge to one pose under ICP: only
      // the best-ranked is refined.
      const Eigen::Vector3d centroid_local = model.centroid - model.surface.origin;
      ranked = DistinctPoses(
          ranked, [&](size_t ci) -> const Eigen::Matrix4d& { return fits[ci].pose; },
          model.diameter, centroid_local, 10.0, 0.2,
          static_cast<size_t>(options.max_hypotheses_per_model));
      // ICP on a crop of the scene and verification, in parallel.
      std::vector<Hypothesis> model_hyps(ranked.size());
      std::vector<char> ok(ranked.size(), 0);
      PERCEPT_RETURN_IF_ERROR(ParallelFor(ranked.size(), workers, [&](size_t hi, int) {
        if (IsCancelled(options.cancelled)) return Cancelled("recognition cancelled");
        const Fit& fit = fits[ranked[hi]];
        Hypothesis h = RefineAndVerify(model, static_cast<int>(mi), fit.pose, model_tree, scene,
                                       range_image ? &*range_image : nullptr, viewpoint_local, res,
                                       options);
        h.detection.correspondences = fit.size;
        h.detection.ransac_inliers = fit.inliers;
        model_hyps[hi] = std::move(h);
        ok[hi] = 1;
        return Status::Ok();
      }));
      AddDistinct(&model_hyps, ok, model, &hyps);
      result.time_hypotheses_s += Seconds(hyp_start);
    }
  }

  const auto verify_start = Clock::now();
  std::vector<int> candidates;
  for (size_t i = 0; i < hyps.size(); ++i) {
    if (hyps[i].detection.passed) candidates.push_back(static_cast<int>(i));
  }
  std::vector<int> selected =
      options.global_verification
          ? GlobalVerification(hyps, candidates, scene.cloud.size(), options.overlap_weight,
                               options.clutter_weight)
          : candidates;
  for (int s : selected) hyps[static_cast<size_t>(s)].detection.accepted = true;
  for (Hypothesis& h : hyps) {
    (h.detection.accepted ? result.detections : result.rejected).push_back(std::move(h.detection));
  }
  auto by_score = [](const Detection& a, const Detection& b) { return a.score > b.score; };
  std::stable_sort(result.detections.begin(), result.detections.end(), by_score);
  std::stable_sort(result.rejected.begin(), result.rejected.end(), by_score);
  result.time_verify_s = Seconds(verify_start);
  result.time_s = Seconds(start);
  return result;
}

}  // namespace percept::recognition3d
