// The incremental mapper. State of the model being built lives in a
// Reconstruction (cameras, registered images, points with their tracks) plus
// the map track -> point; everything else is indexed by dense image indices.
#include "percept/sfm/mapper.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include <spdlog/spdlog.h>

#include "percept/geometry/absolute_pose.h"
#include "percept/geometry/triangulation.h"
#include "percept/optim/bundle_adjustment.h"
#include "percept/sfm/tracks.h"

namespace percept::sfm {

Status MapperOptions::Check() const {
  auto bad = [](const std::string& field, const std::string& range, double value) {
    return InvalidArgument("mapper option " + field + " must be " + range + ", got " +
                           std::to_string(value));
  };
  if (!(init_min_tri_angle_deg >= 0 && init_min_tri_angle_deg < 90))
    return bad("init_min_tri_angle_deg", "in [0, 90)", init_min_tri_angle_deg);
  if (!(init_max_h_f_ratio > 0 && init_max_h_f_ratio <= 1))
    return bad("init_max_h_f_ratio", "in (0, 1]", init_max_h_f_ratio);
  if (init_min_inliers < 5) return bad("init_min_inliers", ">= 5", init_min_inliers);
  if (init_min_points < 1) return bad("init_min_points", ">= 1", init_min_points);
  if (init_max_trials < 1) return bad("init_max_trials", ">= 1", init_max_trials);
  if (!(abs_pose_max_error_px > 0)) return bad("abs_pose_max_error_px", "> 0", abs_pose_max_error_px);
  if (abs_pose_min_inliers < 4) return bad("abs_pose_min_inliers", ">= 4", abs_pose_min_inliers);
  if (!(max_reproj_error_px > 0)) return bad("max_reproj_error_px", "> 0", max_reproj_error_px);
  if (!(min_tri_angle_deg >= 0 && min_tri_angle_deg < 90))
    return bad("min_tri_angle_deg", "in [0, 90)", min_tri_angle_deg);
  if (local_ba_images < 1) return bad("local_ba_images", ">= 1", local_ba_images);
  if (!(global_ba_growth > 0)) return bad("global_ba_growth", "> 0", global_ba_growth);
  if (ba_max_iterations < 1) return bad("ba_max_iterations", ">= 1", ba_max_iterations);
  if (min_model_size < 2) return bad("min_model_size", ">= 2", min_model_size);
  if (max_models < 1) return bad("max_models", ">= 1", max_models);
  if (num_threads < 0) return bad("num_threads", ">= 0", num_threads);
  return Status::Ok();
}

namespace {

using geometry::TwoViewConfig;

Eigen::Matrix3d CalibrationMatrix(const Camera& camera) {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  const double* extra = nullptr;
  camera_internal::Intrinsics(camera.model, camera.params.data(), &fx, &fy, &cx, &cy, &extra);
  Eigen::Matrix3d K;
  K << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return K;
}

class Mapper {
 public:
  Mapper(const MapperInput& input, const MapperOptions& options,
         const MapperCallbacks& callbacks)
      : in_(input), opt_(options), cb_(callbacks) {}

  StatusOr<MapperResult> Run();

 private:
  // --- setup -----------------------------------------------------------------
  Status Index();

  // --- model state -----------------------------------------------------------
  void ResetModel();
  const Camera& CameraOf(uint32_t image) const;
  bool KnownIntrinsics(uint32_t image) const {
    return in_.cameras[camera_index_[image]].known_intrinsics;
  }
  Eigen::Vector2d Pixel(uint32_t image, uint32_t kp) const {
    return in_.images[image].keypoints[kp];
  }
  Eigen::Vector2d Normalized(uint32_t image, uint32_t kp) const;
  Image& ImageAt(uint32_t image) { return rec_.images().at(in_.images[image].id); }
  void AddImage(uint32_t image, const Rigid3& cam_from_world, const Camera* refined);
  Point3DId AddPoint(int32_t track, const Eigen::Vector3d& xyz,
                     const std::vector<TrackElement>& elements);
  void AddObservation(Point3DId id, uint32_t image, uint32_t kp);
  void DeleteObservation(Point3DId id, size_t element);
  void DeletePoint(Point3DId id);

  // --- steps -----------------------------------------------------------------
  bool TriangulateTrack(int32_t track);
  size_t TriangulateImage(uint32_t image);
  size_t CompleteAndRetriangulate();
  size_t FilterPoints(const std::vector<Point3DId>& ids);
  std::vector<Point3DId> AllPoints() const;
  StatusOr<optim::BundleAdjustmentReport> Adjust(const optim::BundleAdjustmentConfig& config,
                                                 optim::LossType loss);
  Status LocalBundleAdjustment(uint32_t image);
  Status GlobalBundleAdjustment();
  Status GlobalRefinement();
  StatusOr<bool> TryInitialPair(size_t pair);
  std::vector<size_t> InitialPairCandidates() const;
  std::vector<uint32_t> NextImageCandidates() const;
  bool TryRegister(uint32_t image);
  StatusOr<bool> BuildModel();

  const MapperInput& in_;
  const MapperOptions& opt_;
  const MapperCallbacks& cb_;
  MapperResult result_;

  std::unordered_map<ImageId, uint32_t> index_of_image_;
  std::unordered_map<CameraId, uint32_t> index_of_camera_;
  std::vector<uint32_t> camera_index_;           // per image
  std::vector<std::vector<size_t>> pairs_of_;    // verified pairs per image
  TrackSet tracks_;
  std::vector<uint8_t> done_;                    // image belongs to a kept model
  std::vector<std::string> reason_;              // why it is not registered
  std::set<size_t> tried_init_pairs_;

  // The model being built.
  Reconstruction rec_;
  std::vector<Point3DId> point_of_track_;
  std::unordered_map<Point3DId, int32_t> track_of_point_;
  std::vector<uint8_t> registered_;
  std::vector<int> failed_at_size_;              // registered count at the last failure
  uint64_t next_point_id_ = 1;
  size_t global_ba_size_ = 0;
};

Status Mapper::Index() {
  for (uint32_t c = 0; c < in_.cameras.size(); ++c) {
    const Camera& cam = in_.cameras[c].camera;
    PERCEPT_RETURN_IF_ERROR(cam.Check());
    if (!index_of_camera_.emplace(cam.id, c).second)
      return InvalidArgument("mapper input: camera " + std::to_string(cam.id.value()) +
                             " is listed twice");
  }
  const size_t n = in_.images.size();
  camera_index_.resize(n);
  std::vector<uint32_t> num_keypoints(n);
  for (uint32_t i = 0; i < n; ++i) {
    const MapperImage& im = in_.images[i];
    if (!index_of_image_.emplace(im.id, i).second)
      return InvalidArgument("mapper input: image " + std::to_string(im.id.value()) +
                             " is listed twice");
    auto c = index_of_camera_.find(im.camera_id);
    if (c == index_of_camera_.end())
      return InvalidArgument("mapper input: image " + im.name + " names camera " +
                             std::to_string(im.camera_id.value()) + ", which is not given");
    camera_index_[i] = c->second;
    num_keypoints[i] = static_cast<uint32_t>(im.keypoints.size());
  }
  pairs_of_.assign(n, {});
  std::vector<PairCorrespondences> corr;
  for (size_t p = 0; p < in_.pairs.size(); ++p) {
    const MapperPair& mp = in_.pairs[p];
    auto a = index_of_image_.find(mp.image1), b = index_of_image_.find(mp.image2);
    if (a == index_of_image_.end() || b == index_of_image_.end())
      return InvalidArgument("mapper input: pair " + std::to_string(mp.image1.value()) + "-" +
                             std::to_string(mp.image2.value()) + " names an unknown image");
    if (mp.config == TwoViewConfig::kUnverified || mp.config == TwoViewConfig::kDegenerate)
      continue;
    for (const auto& [k1, k2] : mp.inliers) {
      if (k1 >= num_keypoints[a->second] || k2 >= num_keypoints[b->second])
        return InvalidArgument("mapper input: pair " + std::to_string(mp.image1.value()) + "-" +
                               std::to_string(mp.image2.value()) +
                               " has an inlier beyond the keypoints of its images");
    }
    pairs_of_[a->second].push_back(p);
    pairs_of_[b->second].push_back(p);
    corr.push_back({a->second, b->second, mp.inliers});
  }
  tracks_ = BuildTracks(num_keypoints, corr);
  result_.stats.tracks = tracks_.tracks.size();
  size_t elements = 0;
  for (const auto& t : tracks_.tracks) elements += t.size();
  result_.stats.mean_track_length =
      tracks_.tracks.empty() ? 0.0 : static_cast<double>(elements) / tracks_.tracks.size();
  result_.stats.skipped_track_matches = tracks_.skipped_matches;
  done_.assign(n, 0);
  reason_.assign(n, "");
  for (uint32_t i = 0; i < n; ++i) {
    if (pairs_of_[i].empty()) reason_[i] = "no verified pair";
  }
  spdlog::info("sfm: {} images, {} verified pairs, {} tracks of mean length {:.2f} ({} "
               "matches skipped: they would repeat an image in a track)",
               n, corr.size(), tracks_.tracks.size(), result_.stats.mean_track_length,
               tracks_.skipped_matches);
  return Status::Ok();
}

void Mapper::ResetModel() {
  rec_ = Reconstruction();
  point_of_track_.assign(tracks_.tracks.size(), Point3DId::Invalid());
  track_of_point_.clear();
  registered_.assign(in_.images.size(), 0);
  failed_at_size_.assign(in_.images.size(), -1);
  global_ba_size_ = 0;
}

const Camera& Mapper::CameraOf(uint32_t image) const {
  const MapperCamera& mc = in_.cameras[camera_index_[image]];
  const Camera* c = rec_.cameras().Find(mc.camera.id);
  return c != nullptr ? *c : mc.camera;
}

Eigen::Vector2d Mapper::Normalized(uint32_t image, uint32_t kp) const {
  const Camera& cam = CameraOf(image);
  const Eigen::Vector2d px = Pixel(image, kp);
  double ray[3];
  Unproject(cam.model, cam.params.data(), px.data(), ray);
  return {ray[0], ray[1]};
}

void Mapper::AddImage(uint32_t image, const Rigid3& cam_from_world, const Camera* refined) {
  const MapperImage& mi = in_.images[image];
  const MapperCamera& mc = in_.cameras[camera_index_[image]];
  if (!rec_.cameras().Contains(mc.camera.id))
    rec_.cameras().Insert(mc.camera.id, refined != nullptr ? *refined : mc.camera);
  Image im;
  im.id = mi.id;
  im.camera_id = mi.camera_id;
  im.name = mi.name;
  im.cam_from_world = cam_from_world;
  im.points2D.resize(mi.keypoints.size());
  for (size_t k = 0; k < mi.keypoints.size(); ++k) im.points2D[k].xy = mi.keypoints[k];
  rec_.images().Insert(mi.id, std::move(im));
  registered_[image] = 1;
}

Point3DId Mapper::AddPoint(int32_t track, const Eigen::Vector3d& xyz,
                           const std::vector<TrackElement>& elements) {
  const Point3DId id(next_point_id_++);
  Point3D p;
  p.id = id;
  p.xyz = xyz;
  for (const TrackElement& e : elements) {
    p.track.push_back({in_.images[e.image].id, e.keypoint});
    ImageAt(e.image).points2D[e.keypoint].point3D_id = id;
  }
  rec_.points3D().Insert(id, std::move(p));
  point_of_track_[static_cast<size_t>(track)] = id;
  track_of_point_[id] = track;
  return id;
}

void Mapper::AddObservation(Point3DId id, uint32_t image, uint32_t kp) {
  rec_.points3D().at(id).track.push_back({in_.images[image].id, kp});
  ImageAt(image).points2D[kp].point3D_id = id;
}

void Mapper::DeleteObservation(Point3DId id, size_t element) {
  Point3D& p = rec_.points3D().at(id);
  const percept::TrackElement e = p.track[element];
  rec_.images().at(e.image_id).points2D[e.point2D_idx].point3D_id = Point3DId::Invalid();
  p.track.erase(p.track.begin() + static_cast<std::ptrdiff_t>(element));
  ++result_.stats.observations_filtered;
  if (p.track.size() < 2) DeletePoint(id);
}

void Mapper::DeletePoint(Point3DId id) {
  Point3D& p = rec_.points3D().at(id);
  for (const percept::TrackElement& e : p.track)
    rec_.images().at(e.image_id).points2D[e.point2D_idx].point3D_id = Point3DId::Invalid();
  auto t = track_of_point_.find(id);
  if (t != track_of_point_.end()) {
    point_of_track_[static_cast<size_t>(t->second)] = Point3DId::Invalid();
    track_of_point_.erase(t);
  }
  rec_.points3D().Erase(id);
  ++result_.stats.points_filtered;
}

// Triangulates the registered elements of a track that has no point yet.
bool Mapper::TriangulateTrack(int32_t track) {
  if (point_of_track_[static_cast<size_t>(track)].IsValid()) return false;
  std::vector<TrackElement> elems;
  for (const TrackElement& e : tracks_.tracks[static_cast<size_t>(track)]) {
    if (registered_[e.image]) elems.push_back(e);
  }
  if (elems.size() < 2) return false;
  std::vector<const Camera*> cams;
  std::vector<Rigid3> poses;
  std::vector<Eigen::Vector2d> pixels;
  for (const TrackElement& e : elems) {
    cams.push_back(&CameraOf(e.image));
    poses.push_back(ImageAt(e.image).cam_from_world);
    pixels.push_back(Pixel(e.image, e.keypoint));
  }
  geometry::TriangulationOptions topt;
  topt.max_error_px = opt_.max_reproj_error_px;
  topt.min_tri_angle_deg = opt_.min_tri_angle_deg;
  topt.seed = opt_.seed + static_cast<uint64_t>(track);
  const geometry::TriangulationResult tr = geometry::TriangulateTrack(cams, poses, pixels, topt);
  if (!tr.success) return false;
  std::vector<TrackElement> inliers;
  for (size_t i = 0; i < elems.size(); ++i) {
    if (tr.inlier_mask[i]) inliers.push_back(elems[i]);
  }
  if (inliers.size() < 2) return false;
  AddPoint(track, tr.point, inliers);
  return true;
}

size_t Mapper::TriangulateImage(uint32_t image) {
  size_t n = 0;
  const std::vector<int32_t>& of = tracks_.track_of[image];
  for (size_t k = 0; k < of.size(); ++k) {
    if (of[k] >= 0 && TriangulateTrack(of[k])) ++n;
  }
  return n;
}

// Adds the registered, unobserved elements of every point's track that
// reproject within the threshold, then triangulates the tracks still
// without a point.
size_t Mapper::CompleteAndRetriangulate() {
  size_t added = 0;
  for (size_t t = 0; t < tracks_.tracks.size(); ++t) {
    const Point3DId id = point_of_track_[t];
    if (!id.IsValid()) {
      if (TriangulateTrack(static_cast<int32_t>(t))) ++added;
      continue;
    }
    for (const TrackElement& e : tracks_.tracks[t]) {
      if (!registered_[e.image]) continue;
      Image& im = ImageAt(e.image);
      if (im.points2D[e.keypoint].point3D_id == id) continue;
      if (im.points2D[e.keypoint].HasPoint3D()) continue;  // cannot happen: one track per keypoint
      const double err = geometry::ReprojectionErrorPx(CameraOf(e.image), im.cam_from_world,
                                                       rec_.points3D().at(id).xyz,
                                                       Pixel(e.image, e.keypoint));
      if (err <= opt_.max_reproj_error_px) {
        AddObservation(id, e.image, e.keypoint);
        ++added;
      }
    }
  }
  return added;
}

// Drops observations above the reprojection threshold (or behind the
// camera), then points under two observations or whose largest
// triangulation angle is under the minimum. Returns the points removed.
size_t Mapper::FilterPoints(const std::vector<Point3DId>& ids) {
  size_t removed = 0;
  for (Point3DId id : ids) {
    Point3D* p = rec_.points3D().Find(id);
    if (p == nullptr) continue;
    double sum = 0;
    size_t kept = 0;
    for (size_t i = p->track.size(); i-- > 0;) {
      const percept::TrackElement& e = p->track[i];
      const Image& im = rec_.images().at(e.image_id);
      const double err = geometry::ReprojectionErrorPx(rec_.cameras().at(im.camera_id),
                                                       im.cam_from_world, p->xyz,
                                                       im.points2D[e.point2D_idx].xy);
      if (!(err <= opt_.max_reproj_error_px)) {
        const bool last = p->track.size() <= 2;
        DeleteObservation(id, i);
        if (last) break;  // the point is gone
      } else {
        sum += err;
        ++kept;
      }
    }
    p = rec_.points3D().Find(id);
    if (p == nullptr) {
      ++removed;
      continue;
    }
    double max_angle = 0;
    std::vector<Eigen::Vector3d> centres;
    for (const percept::TrackElement& e : p->track)
      centres.push_back(rec_.images().at(e.image_id).cam_from_world.Center());
    for (size_t a = 0; a < centres.size() && max_angle < opt_.min_tri_angle_deg; ++a) {
      for (size_t b = a + 1; b < centres.size(); ++b) {
        max_angle = std::max(max_angle,
                             geometry::TriangulationAngleDeg(centres[a], centres[b], p->xyz));
      }
    }
    if (max_angle < opt_.min_tri_angle_deg) {
      DeletePoint(id);
      ++removed;
      continue;
    }
    p->error = kept > 0 ? sum / static_cast<double>(kept) : -1.0;
  }
  return removed;
}

std::vector<Point3DId> Mapper::AllPoints() const {
  std::vector<Point3DId> ids;
  ids.reserve(rec_.points3D().size());
  for (const Point3D& p : rec_.points3D()) ids.push_back(p.id);
  return ids;
}

// Known intrinsics stay fixed (cameras of the model being built only).
void AddConstantCameras(const MapperInput& in, const MapperOptions& opt,
                        const Reconstruction& rec, optim::BundleAdjustmentConfig* config) {
  if (opt.refine_known_intrinsics) return;
  for (const MapperCamera& c : in.cameras) {
    if (c.known_intrinsics && rec.cameras().Contains(c.camera.id))
      config->constant_cameras.push_back(c.camera.id);
  }
}

StatusOr<optim::BundleAdjustmentReport> Mapper::Adjust(
    const optim::BundleAdjustmentConfig& config, optim::LossType loss) {
  optim::BundleAdjustmentOptions bopt;
  bopt.loss = loss;
  bopt.loss_scale = 1.0;
  bopt.max_iterations = opt_.ba_max_iterations;
  bopt.num_threads = opt_.num_threads;
  bopt.cancelled = cb_.cancelled;
  PERCEPT_ASSIGN_OR_RETURN(optim::BundleAdjustmentReport r,
                           optim::BundleAdjust(&rec_, config, bopt));
  if (!r.success) spdlog::warn("sfm: bundle adjustment did not converge: {}", r.termination);
  result_.stats.ba_time_s += r.time_s;
  return r;
}

Status Mapper::LocalBundleAdjustment(uint32_t image) {
  // The window: the new image and the registered images sharing the most
  // points with it.
  std::unordered_map<ImageId, size_t> shared;
  const Image& im = ImageAt(image);
  for (const Point2D& p2 : im.points2D) {
    if (!p2.HasPoint3D()) continue;
    for (const percept::TrackElement& e : rec_.points3D().at(p2.point3D_id).track) {
      if (e.image_id != im.id) ++shared[e.image_id];
    }
  }
  std::vector<std::pair<size_t, ImageId>> ranked;
  for (const auto& [id, n] : shared) ranked.push_back({n, id});
  std::sort(ranked.begin(), ranked.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first > b.first : a.second < b.second;
  });
  std::set<ImageId> window = {im.id};
  for (const auto& [n, id] : ranked) {
    if (window.size() >= static_cast<size_t>(opt_.local_ba_images)) break;
    window.insert(id);
  }
  // Variable points: those the window sees. Other images that see them enter
  // with constant poses; points those images see beyond the window's stay
  // constant.
  std::unordered_set<Point3DId> variable;
  for (ImageId id : window) {
    for (const Point2D& p2 : rec_.images().at(id).points2D) {
      if (p2.HasPoint3D()) variable.insert(p2.point3D_id);
    }
  }
  std::set<ImageId> others;
  for (Point3DId pid : variable) {
    for (const percept::TrackElement& e : rec_.points3D().at(pid).track) {
      if (!window.count(e.image_id)) others.insert(e.image_id);
    }
  }
  optim::BundleAdjustmentConfig config;
  config.images.assign(window.begin(), window.end());
  config.images.insert(config.images.end(), others.begin(), others.end());
  config.constant_poses.assign(others.begin(), others.end());
  std::unordered_set<Point3DId> constant;
  for (ImageId id : others) {
    for (const Point2D& p2 : rec_.images().at(id).points2D) {
      if (p2.HasPoint3D() && !variable.count(p2.point3D_id)) constant.insert(p2.point3D_id);
    }
  }
  config.constant_points.assign(constant.begin(), constant.end());
  std::sort(config.constant_points.begin(), config.constant_points.end());
  AddConstantCameras(in_, opt_, rec_, &config);
  // A camera whose images are all constant is not refined by a local window.
  // Soft-L1 (1 px) in the local window, whose new points are not yet filtered.
  PERCEPT_RETURN_IF_ERROR(Adjust(config, optim::LossType::kSoftL1).status());
  ++result_.stats.local_ba;
  std::vector<Point3DId> ids(variable.begin(), variable.end());
  std::sort(ids.begin(), ids.end());
  FilterPoints(ids);
  return Status::Ok();
}

Status Mapper::GlobalBundleAdjustment() {
  optim::BundleAdjustmentConfig config;
  AddConstantCameras(in_, opt_, rec_, &config);
  PERCEPT_ASSIGN_OR_RETURN(optim::BundleAdjustmentReport r,
                           Adjust(config, optim::LossType::kTrivial));
  ++result_.stats.global_ba;
  spdlog::debug("sfm: global BA on {} images, {} points: rms {:.3f} -> {:.3f} px, {} iterations",
                rec_.images().size(), rec_.points3D().size(), r.initial_rms_px, r.final_rms_px,
                r.iterations);
  return Status::Ok();
}

// Complete tracks, bundle-adjust everything and filter, repeated while the
// filter removes a noticeable share of the points (as COLMAP iterates).
Status Mapper::GlobalRefinement() {
  CompleteAndRetriangulate();
  for (int iter = 0; iter < 3; ++iter) {
    PERCEPT_RETURN_IF_ERROR(GlobalBundleAdjustment());
    const size_t before = rec_.points3D().size();
    const size_t removed = FilterPoints(AllPoints());
    const size_t added = CompleteAndRetriangulate();
    if (removed + added < std::max<size_t>(1, before / 100)) break;
  }
  global_ba_size_ = rec_.images().size();
  return Status::Ok();
}

std::vector<size_t> Mapper::InitialPairCandidates() const {
  struct Candidate {
    size_t pair;
    bool angle_ok;
    size_t inliers;
  };
  std::vector<Candidate> c;
  for (size_t p = 0; p < in_.pairs.size(); ++p) {
    const MapperPair& mp = in_.pairs[p];
    if (tried_init_pairs_.count(p)) continue;
    if (mp.config != TwoViewConfig::kCalibrated && mp.config != TwoViewConfig::kUncalibrated)
      continue;
    const uint32_t a = index_of_image_.at(mp.image1), b = index_of_image_.at(mp.image2);
    if (done_[a] || done_[b]) continue;
    if (mp.inliers.size() < static_cast<size_t>(opt_.init_min_inliers)) continue;
    if (mp.h_f_inlier_ratio >= opt_.init_max_h_f_ratio) continue;
    c.push_back({p, mp.median_tri_angle_deg >= opt_.init_min_tri_angle_deg, mp.inliers.size()});
  }
  // Pairs with enough triangulation angle first, then by inliers; the rest
  // after them by angle (wide baselines are better conditioned).
  std::sort(c.begin(), c.end(), [this](const Candidate& x, const Candidate& y) {
    if (x.angle_ok != y.angle_ok) return x.angle_ok;
    if (x.angle_ok) {
      if (x.inliers != y.inliers) return x.inliers > y.inliers;
    } else {
      const double ax = in_.pairs[x.pair].median_tri_angle_deg;
      const double ay = in_.pairs[y.pair].median_tri_angle_deg;
      if (ax != ay) return ax > ay;
    }
    return x.pair < y.pair;
  });
  std::vector<size_t> out;
  for (const Candidate& x : c) out.push_back(x.pair);
  return out;
}

StatusOr<bool> Mapper::TryInitialPair(size_t pair) {
  tried_init_pairs_.insert(pair);
  ++result_.stats.init_pairs_tried;
  ResetModel();
  const MapperPair& mp = in_.pairs[pair];
  const uint32_t a = index_of_image_.at(mp.image1), b = index_of_image_.at(mp.image2);
  Rigid3 cam2_from_cam1 = mp.cam2_from_cam1;
  if (mp.config == TwoViewConfig::kUncalibrated) {
    // E from F with the (prior) intrinsics, then the pose by cheirality.
    const Eigen::Matrix3d E =
        CalibrationMatrix(CameraOf(b)).transpose() * mp.F * CalibrationMatrix(CameraOf(a));
    geometry::Points2D x1, x2;
    for (const auto& [k1, k2] : mp.inliers) {
      x1.push_back(Normalized(a, k1));
      x2.push_back(Normalized(b, k2));
    }
    const size_t in_front = geometry::RecoverPoseFromEssential(E, x1, x2, &cam2_from_cam1);
    if (in_front < static_cast<size_t>(opt_.init_min_points)) return false;
  }
  AddImage(a, Rigid3(), nullptr);
  AddImage(b, cam2_from_cam1, nullptr);
  TriangulateImage(a);
  if (rec_.points3D().size() < static_cast<size_t>(opt_.init_min_points)) {
    spdlog::debug("sfm: initial pair {} / {}: {} points triangulated, too few",
                  in_.images[a].name, in_.images[b].name, rec_.points3D().size());
    return false;
  }
  PERCEPT_RETURN_IF_ERROR(GlobalRefinement());
  const size_t points = rec_.points3D().size();
  spdlog::info("sfm: initial pair {} / {}: {} inliers, {:.1f} deg median angle, {} points",
               in_.images[a].name, in_.images[b].name, mp.inliers.size(),
               mp.median_tri_angle_deg, points);
  return points >= static_cast<size_t>(opt_.init_min_points);
}

// Unregistered images seeing triangulated points, best first by COLMAP's
// visibility-pyramid score (how many and how spread out the points are).
std::vector<uint32_t> Mapper::NextImageCandidates() const {
  constexpr int kLevels = 6;
  std::vector<std::pair<double, uint32_t>> scored;
  for (uint32_t i = 0; i < in_.images.size(); ++i) {
    if (registered_[i] || done_[i]) continue;
    if (failed_at_size_[i] == static_cast<int>(rec_.images().size())) continue;
    const Camera& cam = CameraOf(i);
    const double w = std::max<double>(1, static_cast<double>(cam.width));
    const double h = std::max<double>(1, static_cast<double>(cam.height));
    std::vector<std::unordered_set<uint32_t>> cells(kLevels);
    size_t n = 0;
    const std::vector<int32_t>& of = tracks_.track_of[i];
    for (size_t k = 0; k < of.size(); ++k) {
      if (of[k] < 0 || !point_of_track_[static_cast<size_t>(of[k])].IsValid()) continue;
      ++n;
      const Eigen::Vector2d px = Pixel(i, static_cast<uint32_t>(k));
      for (int l = 0; l < kLevels; ++l) {
        const int s = 2 << l;  // 2, 4, ..., 64 cells per side
        const int cx = std::clamp(static_cast<int>(px.x() / w * s), 0, s - 1);
        const int cy = std::clamp(static_cast<int>(px.y() / h * s), 0, s - 1);
        cells[static_cast<size_t>(l)].insert(static_cast<uint32_t>(cy * s + cx));
      }
    }
    if (n == 0) continue;
    double score = 0;
    for (int l = 0; l < kLevels; ++l)
      score += static_cast<double>(cells[static_cast<size_t>(l)].size()) * (2 << l);
    scored.push_back({score, i});
  }
  std::sort(scored.begin(), scored.end(), [](const auto& x, const auto& y) {
    return x.first != y.first ? x.first > y.first : x.second < y.second;
  });
  std::vector<uint32_t> out;
  for (const auto& s : scored) out.push_back(s.second);
  return out;
}

bool Mapper::TryRegister(uint32_t image) {
  ++result_.stats.registrations_tried;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  std::vector<std::pair<uint32_t, Point3DId>> corr;  // keypoint, point
  const std::vector<int32_t>& of = tracks_.track_of[image];
  for (size_t k = 0; k < of.size(); ++k) {
    if (of[k] < 0) continue;
    const Point3DId id = point_of_track_[static_cast<size_t>(of[k])];
    if (!id.IsValid()) continue;
    pixels.push_back(Pixel(image, static_cast<uint32_t>(k)));
    points.push_back(rec_.points3D().at(id).xyz);
    corr.push_back({static_cast<uint32_t>(k), id});
  }
  auto fail = [&](const std::string& why) {
    reason_[image] = why;
    failed_at_size_[image] = static_cast<int>(rec_.images().size());
    ++result_.stats.registrations_failed;
    spdlog::debug("sfm: {} not registered: {}", in_.images[image].name, why);
    return false;
  };
  if (corr.size() < static_cast<size_t>(opt_.abs_pose_min_inliers)) {
    return fail("too few 2D-3D correspondences: " + std::to_string(corr.size()) + " < " +
                std::to_string(opt_.abs_pose_min_inliers));
  }
  const MapperCamera& mc = in_.cameras[camera_index_[image]];
  const bool camera_new = !rec_.cameras().Contains(mc.camera.id);
  geometry::AbsolutePoseOptions aopt;
  aopt.max_error_px = opt_.abs_pose_max_error_px;
  aopt.min_inliers = static_cast<size_t>(opt_.abs_pose_min_inliers);
  aopt.ransac.seed = opt_.seed + image;
  aopt.refine_focal_length = camera_new && !mc.known_intrinsics;
  const geometry::AbsolutePoseResult r =
      geometry::EstimateAbsolutePose(CameraOf(image), pixels, points, aopt);
  if (!r.success) return fail("PnP failed: " + r.failure);
  AddImage(image, r.cam_from_world, aopt.refine_focal_length ? &r.camera : nullptr);
  for (size_t i = 0; i < corr.size(); ++i) {
    if (r.inlier_mask[i]) AddObservation(corr[i].second, image, corr[i].first);
  }
  const size_t new_points = TriangulateImage(image);
  reason_[image].clear();
  spdlog::debug("sfm: registered {} ({} of {} correspondences inliers, {} new points)",
                in_.images[image].name, r.num_inliers, corr.size(), new_points);
  return true;
}

// Builds one model from the images not yet in a kept model. Returns false
// when no initial pair works.
StatusOr<bool> Mapper::BuildModel() {
  bool initialised = false;
  int trials = 0;
  for (size_t pair : InitialPairCandidates()) {
    if (trials++ >= opt_.init_max_trials) break;
    if (cb_.tick) PERCEPT_RETURN_IF_ERROR(cb_.tick());
    PERCEPT_ASSIGN_OR_RETURN(bool ok, TryInitialPair(pair));
    if (ok) {
      initialised = true;
      break;
    }
  }
  if (!initialised) {
    ResetModel();
    return false;
  }
  if (cb_.on_register) cb_.on_register(rec_.images().size(), in_.images.size());
  while (true) {
    if (cb_.tick) PERCEPT_RETURN_IF_ERROR(cb_.tick());
    bool registered = false;
    for (uint32_t image : NextImageCandidates()) {
      if (!TryRegister(image)) continue;
      registered = true;
      PERCEPT_RETURN_IF_ERROR(LocalBundleAdjustment(image));
      if (static_cast<double>(rec_.images().size()) >=
          static_cast<double>(global_ba_size_) * (1.0 + opt_.global_ba_growth)) {
        PERCEPT_RETURN_IF_ERROR(GlobalRefinement());
      }
      if (cb_.on_register) cb_.on_register(rec_.images().size(), in_.images.size());
      break;
    }
    if (!registered) break;
  }
  PERCEPT_RETURN_IF_ERROR(GlobalRefinement());
  return true;
}

StatusOr<MapperResult> Mapper::Run() {
  PERCEPT_RETURN_IF_ERROR(opt_.Check());
  PERCEPT_RETURN_IF_ERROR(Index());
  ResetModel();
  while (static_cast<int>(result_.models.size()) < opt_.max_models) {
    PERCEPT_ASSIGN_OR_RETURN(bool built, BuildModel());
    if (!built) break;
    const size_t size = rec_.images().size();
    if (size >= static_cast<size_t>(opt_.min_model_size)) {
      for (uint32_t i = 0; i < in_.images.size(); ++i) {
        if (registered_[i]) done_[i] = 1;
      }
      spdlog::info("sfm: model {}: {} images, {} points", result_.models.size(), size,
                   rec_.points3D().size());
      result_.models.push_back(std::move(rec_));
      ResetModel();
      if (!opt_.multiple_models) break;
    } else {
      for (uint32_t i = 0; i < in_.images.size(); ++i) {
        if (registered_[i])
          reason_[i] = "only in a model of " + std::to_string(size) +
                       " images, under min_model_size " + std::to_string(opt_.min_model_size);
      }
      ResetModel();
    }
  }
  std::stable_sort(result_.models.begin(), result_.models.end(),
                   [](const Reconstruction& x, const Reconstruction& y) {
                     return x.images().size() > y.images().size();
                   });
  for (uint32_t i = 0; i < in_.images.size(); ++i) {
    if (done_[i]) continue;
    std::string why = reason_[i];
    if (why.empty()) {
      why = result_.models.empty() ? "no initial pair could be reconstructed"
                                   : "no 2D-3D correspondences with a model";
    }
    result_.unregistered.push_back({in_.images[i].id, in_.images[i].name, why});
  }
  return std::move(result_);
}

}  // namespace

StatusOr<MapperResult> RunMapper(const MapperInput& input, const MapperOptions& options,
                                 const MapperCallbacks& callbacks) {
  Mapper mapper(input, options, callbacks);
  return mapper.Run();
}

}  // namespace percept::sfm
