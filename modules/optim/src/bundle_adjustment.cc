// Bundle adjustment of a Reconstruction with Ceres. One translation unit holds
// the whole autodiff template family: one cost functor per intrinsics block
// size (3, 4, 5 or 8 parameters), which calls percept::Project with the model
// chosen at run time.
#include "percept/optim/bundle_adjustment.h"

#include <ceres/ceres.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "ceres_common.h"
#include "percept/core/camera.h"
#include "percept/core/parallel.h"

namespace percept::optim {

const char* LossTypeName(LossType loss) {
  switch (loss) {
    case LossType::kTrivial:
      return "trivial";
    case LossType::kSoftL1:
      return "soft_l1";
    case LossType::kHuber:
      return "huber";
    case LossType::kCauchy:
      return "cauchy";
  }
  return "unknown";
}

std::optional<LossType> LossTypeFromName(const std::string& name) {
  for (LossType l : {LossType::kTrivial, LossType::kSoftL1, LossType::kHuber,
                     LossType::kCauchy}) {
    if (name == LossTypeName(l)) return l;
  }
  return std::nullopt;
}

const char* SolverOptionName(BundleAdjustmentOptions::Solver solver) {
  using Solver = BundleAdjustmentOptions::Solver;
  switch (solver) {
    case Solver::kAuto:
      return "auto";
    case Solver::kDenseSchur:
      return "dense_schur";
    case Solver::kSparseSchur:
      return "sparse_schur";
    case Solver::kIterativeSchur:
      return "iterative_schur";
  }
  return "unknown";
}

std::optional<BundleAdjustmentOptions::Solver> SolverOptionFromName(
    const std::string& name) {
  using Solver = BundleAdjustmentOptions::Solver;
  for (Solver s : {Solver::kAuto, Solver::kDenseSchur, Solver::kSparseSchur,
                   Solver::kIterativeSchur}) {
    if (name == SolverOptionName(s)) return s;
  }
  return std::nullopt;
}

Status BundleAdjustmentOptions::Check() const {
  auto bad = [](const std::string& field, double v, const std::string& want) {
    return InvalidArgument("bundle adjustment option " + field + " = " +
                           std::to_string(v) + ": must be " + want);
  };
  if (!std::isfinite(loss_scale) || loss_scale <= 0)
    return bad("loss_scale", loss_scale, "> 0 (pixels)");
  if (max_iterations < 0) return bad("max_iterations", max_iterations, ">= 0");
  if (!std::isfinite(function_tolerance) || function_tolerance < 0) {
    return bad("function_tolerance", function_tolerance, "finite and >= 0");
  }
  if (!std::isfinite(gradient_tolerance) || gradient_tolerance < 0) {
    return bad("gradient_tolerance", gradient_tolerance, "finite and >= 0");
  }
  if (!std::isfinite(parameter_tolerance) || parameter_tolerance < 0) {
    return bad("parameter_tolerance", parameter_tolerance, "finite and >= 0");
  }
  if (num_threads < 0)
    return bad("num_threads", num_threads, ">= 0 (0 = all cores)");
  if (!LossTypeFromName(LossTypeName(loss)))
    return InvalidArgument("bundle adjustment option loss: unknown value");
  if (!SolverOptionFromName(SolverOptionName(solver))) {
    return InvalidArgument("bundle adjustment option solver: unknown value");
  }
  return Status::Ok();
}

namespace {

// x_cam = R(q) x + t with q in Eigen's storage order (x, y, z, w). Divides by
// |q|^2 so that a quaternion a rounding step off the unit sphere still gives
// a rotation.
template <typename T>
void TransformPoint(const T* q, const T* t, const T* x, T* out) {
  const T u0 = q[0], u1 = q[1], u2 = q[2], w = q[3];
  const T inv_norm2 = T(1) / (u0 * u0 + u1 * u1 + u2 * u2 + w * w);
  // c = u x x, d = u x c; R x = x + 2 (w c + d) / |q|^2.
  const T c0 = u1 * x[2] - u2 * x[1];
  const T c1 = u2 * x[0] - u0 * x[2];
  const T c2 = u0 * x[1] - u1 * x[0];
  const T d0 = u1 * c2 - u2 * c1;
  const T d1 = u2 * c0 - u0 * c2;
  const T d2 = u0 * c1 - u1 * c0;
  const T two = T(2) * inv_norm2;
  out[0] = x[0] + two * (w * c0 + d0) + t[0];
  out[1] = x[1] + two * (w * c1 + d1) + t[1];
  out[2] = x[2] + two * (w * c2 + d2) + t[2];
}

// Residual = projection - observation. False (the evaluation fails, so Ceres
// rejects the step) when the point is at or behind the camera.
template <typename T>
bool Reproject(CameraModelId model, const T* q, const T* t, const T* x,
               const T* params, double obs_x, double obs_y, T* residual) {
  T p[3];
  TransformPoint(q, t, x, p);
  T pixel[2];
  if (!Project(model, params, p, pixel)) return false;
  residual[0] = pixel[0] - T(obs_x);
  residual[1] = pixel[1] - T(obs_y);
  return true;
}

template <int kNumParams>
class ReprojectionCost {
 public:
  ReprojectionCost(CameraModelId model, const Eigen::Vector2d& observed)
      : model_(model), x_(observed.x()), y_(observed.y()) {}

  template <typename T>
  bool operator()(const T* q, const T* t, const T* point, const T* params,
                  T* residual) const {
    return Reproject(model_, q, t, point, params, x_, y_, residual);
  }

  static ceres::CostFunction* Create(CameraModelId model,
                                     const Eigen::Vector2d& observed) {
    return new ceres::AutoDiffCostFunction<ReprojectionCost, 2, 4, 3, 3,
                                           kNumParams>(
        new ReprojectionCost(model, observed));
  }

 private:
  CameraModelId model_;
  double x_, y_;
};

ceres::CostFunction* MakeReprojectionCost(CameraModelId model,
                                          const Eigen::Vector2d& observed) {
  switch (CameraModelNumParams(model)) {
    case 3:
      return ReprojectionCost<3>::Create(model, observed);
    case 4:
      return ReprojectionCost<4>::Create(model, observed);
    case 5:
      return ReprojectionCost<5>::Create(model, observed);
    case 8:
      return ReprojectionCost<8>::Create(model, observed);
  }
  return nullptr;
}

// Parameter indices of each intrinsic group, per model.
void IntrinsicGroups(CameraModelId model, std::vector<int>* focal,
                     std::vector<int>* pp, std::vector<int>* extra) {
  const int n = CameraModelNumParams(model);
  switch (model) {
    case CameraModelId::kSimplePinhole:
    case CameraModelId::kSimpleRadial:
    case CameraModelId::kRadial:
      *focal = {0};
      *pp = {1, 2};
      break;
    case CameraModelId::kPinhole:
    case CameraModelId::kOpenCV:
      *focal = {0, 1};
      *pp = {2, 3};
      break;
  }
  extra->clear();
  for (int i = static_cast<int>(focal->size() + pp->size()); i < n; ++i)
    extra->push_back(i);
}

bool AllFinite(const double* v, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) return false;
  }
  return true;
}

// One observation of the problem, for the un-robustified RMS.
struct Observation {
  CameraModelId model;
  const double* q;
  const double* t;
  const double* x;
  const double* params;
  Eigen::Vector2d xy;
};

double RmsPx(const std::vector<Observation>& obs) {
  if (obs.empty()) return 0;
  double sum = 0;
  for (const Observation& o : obs) {
    double r[2];
    if (Reproject(o.model, o.q, o.t, o.x, o.params, o.xy.x(), o.xy.y(), r)) {
      sum += r[0] * r[0] + r[1] * r[1];
    } else {
      return std::numeric_limits<double>::infinity();
    }
  }
  return std::sqrt(sum / static_cast<double>(obs.size()));
}

// Pixel error of one observation, or a negative value when unusable.
double ObservationErrorPx(const Camera& camera, const Rigid3& pose,
                          const Eigen::Vector3d& xyz,
                          const Eigen::Vector2d& xy) {
  const Eigen::Vector3d p = pose * xyz;
  Eigen::Vector2d pixel;
  if (camera.params.size() !=
      static_cast<size_t>(CameraModelNumParams(camera.model)))
    return -1;
  if (!Project(camera.model, camera.params.data(), p.data(), pixel.data()))
    return -1;
  return (pixel - xy).norm();
}

}  // namespace

double MeanReprojectionErrorPx(const Reconstruction& rec,
                               const std::vector<ImageId>& images) {
  double sum = 0;
  size_t n = 0;
  auto add_image = [&](const Image& im) {
    const Camera* cam = rec.cameras().Find(im.camera_id);
    if (cam == nullptr) return;
    for (const Point2D& p2 : im.points2D) {
      if (!p2.HasPoint3D()) continue;
      const Point3D* p3 = rec.points3D().Find(p2.point3D_id);
      if (p3 == nullptr) continue;
      const double e =
          ObservationErrorPx(*cam, im.cam_from_world, p3->xyz, p2.xy);
      if (e >= 0) {
        sum += e;
        ++n;
      }
    }
  };
  if (images.empty()) {
    for (const Image& im : rec.images()) add_image(im);
  } else {
    for (ImageId id : images) {
      if (const Image* im = rec.images().Find(id)) add_image(*im);
    }
  }
  return n == 0 ? 0.0 : sum / static_cast<double>(n);
}

void UpdatePointErrors(Reconstruction* rec,
                       const std::vector<Point3DId>& points) {
  auto update = [&](Point3D& p3) {
    double sum = 0;
    size_t n = 0;
    for (const TrackElement& el : p3.track) {
      const Image* im = rec->images().Find(el.image_id);
      if (im == nullptr || el.point2D_idx >= im->points2D.size()) continue;
      const Camera* cam = rec->cameras().Find(im->camera_id);
      if (cam == nullptr) continue;
      const double e = ObservationErrorPx(*cam, im->cam_from_world, p3.xyz,
                                          im->points2D[el.point2D_idx].xy);
      if (e >= 0) {
        sum += e;
        ++n;
      }
    }
    p3.error = n == 0 ? -1.0 : sum / static_cast<double>(n);
  };
  if (points.empty()) {
    for (Point3D& p3 : rec->points3D()) update(p3);
  } else {
    for (Point3DId id : points) {
      if (Point3D* p3 = rec->points3D().Find(id)) update(*p3);
    }
  }
}

StatusOr<BundleAdjustmentReport> BundleAdjust(
    Reconstruction* rec, const BundleAdjustmentConfig& config,
    const BundleAdjustmentOptions& options) {
  if (rec == nullptr)
    return InvalidArgument("bundle adjustment: no reconstruction given");
  PERCEPT_RETURN_IF_ERROR(options.Check());

  // The images of the problem, in config order (else model order).
  std::vector<ImageId> image_ids;
  std::unordered_set<ImageId> in_problem;
  auto add_image = [&](ImageId id, const char* list) -> Status {
    if (!rec->images().Contains(id)) {
      return InvalidArgument("bundle adjustment: " + std::string(list) +
                             " names image " + std::to_string(id.value()) +
                             ", which is not in the model");
    }
    if (in_problem.insert(id).second) image_ids.push_back(id);
    return Status::Ok();
  };
  if (config.images.empty()) {
    for (const Image& im : rec->images()) {
      if (im.NumPoints3D() > 0)
        PERCEPT_RETURN_IF_ERROR(add_image(im.id, "images"));
    }
  } else {
    for (ImageId id : config.images)
      PERCEPT_RETURN_IF_ERROR(add_image(id, "images"));
  }
  for (ImageId id : config.constant_poses)
    PERCEPT_RETURN_IF_ERROR(add_image(id, "constant_poses"));

  std::unordered_set<ImageId> constant_poses(config.constant_poses.begin(),
                                             config.constant_poses.end());
  std::unordered_set<CameraId> constant_cameras;
  for (CameraId id : config.constant_cameras) {
    if (!rec->cameras().Contains(id)) {
      return InvalidArgument(
          "bundle adjustment: constant_cameras names camera " +
          std::to_string(id.value()) + ", which is not in the model");
    }
    constant_cameras.insert(id);
  }
  std::unordered_set<Point3DId> constant_points;
  for (Point3DId id : config.constant_points) {
    if (!rec->points3D().Contains(id)) {
      return InvalidArgument("bundle adjustment: constant_points names point " +
                             std::to_string(id.value()) +
                             ", which is not in the model");
    }
    constant_points.insert(id);
  }

  ceres::Problem problem;
  // Owned here until the first residual block hands it to the problem.
  std::unique_ptr<ceres::LossFunction> loss_owner(
      internal::MakeLoss(options.loss, options.loss_scale));
  ceres::LossFunction* loss = loss_owner.get();
  std::vector<Observation> observations;
  std::vector<ImageId> used_images;
  std::vector<CameraId> used_cameras;
  std::unordered_set<CameraId> used_camera_set;
  std::vector<Point3DId> used_points;
  std::unordered_set<Point3DId> used_point_set;
  BundleAdjustmentReport report;

  for (ImageId image_id : image_ids) {
    Image& im = rec->images().at(image_id);
    Camera* cam = rec->cameras().Find(im.camera_id);
    const std::string image_name =
        "image " + std::to_string(image_id.value()) + " (" + im.name + ")";
    if (cam == nullptr) {
      return FailedPrecondition(
          "bundle adjustment: " + image_name + " uses camera " +
          std::to_string(im.camera_id.value()) + ", which is not in the model");
    }
    PERCEPT_RETURN_IF_ERROR(cam->Check().WithContext(
        "bundle adjustment: camera " + std::to_string(cam->id.value())));
    if (!AllFinite(cam->params.data(), cam->params.size())) {
      return InvalidArgument("bundle adjustment: camera " +
                             std::to_string(cam->id.value()) +
                             " has a non-finite parameter");
    }
    double* q = im.cam_from_world.rotation.coeffs().data();
    double* t = im.cam_from_world.translation.data();
    if (!AllFinite(q, 4) || !AllFinite(t, 3) ||
        im.cam_from_world.rotation.norm() < 1e-12) {
      return InvalidArgument("bundle adjustment: " + image_name +
                             " has a non-finite pose or a zero quaternion");
    }
    bool image_used = false;
    for (size_t k = 0; k < im.points2D.size(); ++k) {
      const Point2D& p2 = im.points2D[k];
      if (!p2.HasPoint3D()) continue;
      Point3D* p3 = rec->points3D().Find(p2.point3D_id);
      if (p3 == nullptr) {
        return FailedPrecondition("bundle adjustment: " + image_name +
                                  " keypoint " + std::to_string(k) +
                                  " sees point " +
                                  std::to_string(p2.point3D_id.value()) +
                                  ", which is not in the model");
      }
      if (!AllFinite(p3->xyz.data(), 3) || !AllFinite(p2.xy.data(), 2)) {
        return InvalidArgument("bundle adjustment: point " +
                               std::to_string(p3->id.value()) + " or " +
                               image_name + " keypoint " + std::to_string(k) +
                               " is not finite");
      }
      Observation o{cam->model,         q,    t, p3->xyz.data(),
                    cam->params.data(), p2.xy};
      double r[2];
      if (!Reproject(o.model, o.q, o.t, o.x, o.params, o.xy.x(), o.xy.y(), r) ||
          !std::isfinite(r[0]) || !std::isfinite(r[1])) {
        ++report.num_skipped_behind;
        continue;
      }
      problem.AddResidualBlock(MakeReprojectionCost(cam->model, p2.xy), loss, q,
                               t, p3->xyz.data(), cam->params.data());
      loss_owner
          .release();  // the problem owns it now (releasing again is a no-op)
      observations.push_back(o);
      image_used = true;
      if (used_point_set.insert(p3->id).second) used_points.push_back(p3->id);
    }
    if (image_used) {
      used_images.push_back(image_id);
      if (used_camera_set.insert(cam->id).second)
        used_cameras.push_back(cam->id);
    }
  }
  if (observations.empty()) {
    return FailedPrecondition(
        "bundle adjustment: the problem has no observations (" +
        std::to_string(image_ids.size()) + " images, " +
        std::to_string(report.num_skipped_behind) +
        " observations at or behind the camera)");
  }
  if (report.num_skipped_behind > 0) {
    spdlog::debug(
        "bundle adjustment: left out {} observations at or behind the camera",
        report.num_skipped_behind);
  }

  // Poses, with the gauge.
  bool any_constant_pose = false, any_constant_point = false;
  for (ImageId id : used_images)
    any_constant_pose |= constant_poses.count(id) > 0;
  for (Point3DId id : used_points)
    any_constant_point |= constant_points.count(id) > 0;
  const bool fix_gauge =
      options.refine_extrinsics && !any_constant_pose && !any_constant_point;
  size_t free_pose_blocks = 0;
  if (fix_gauge) {
    const Rigid3& first = rec->images().at(used_images[0]).cam_from_world;
    constant_poses.insert(used_images[0]);
    for (size_t i = 1; i < used_images.size(); ++i) {
      Image& second = rec->images().at(used_images[i]);
      const Eigen::Vector3d baseline =
          second.cam_from_world.rotation *
          (second.cam_from_world.Center() - first.Center());
      if (baseline.norm() <= 1e-12 * std::max(1.0, first.Center().norm()))
        continue;
      Eigen::Index axis = 0;
      baseline.cwiseAbs().maxCoeff(&axis);
      problem.SetManifold(
          second.cam_from_world.translation.data(),
          new ceres::SubsetManifold(3, {static_cast<int>(axis)}));
      spdlog::debug(
          "bundle adjustment: gauge: pose of image {} fixed, translation {} of "
          "image {}",
          used_images[0].value(), "xyz"[axis], used_images[i].value());
      break;
    }
  }
  for (ImageId id : used_images) {
    Image& im = rec->images().at(id);
    double* q = im.cam_from_world.rotation.coeffs().data();
    double* t = im.cam_from_world.translation.data();
    if (!options.refine_extrinsics || constant_poses.count(id) > 0) {
      problem.SetParameterBlockConstant(q);
      problem.SetParameterBlockConstant(t);
    } else {
      im.cam_from_world.rotation.normalize();
      problem.SetManifold(q, new ceres::EigenQuaternionManifold());
      free_pose_blocks += 2;
    }
  }

  // Intrinsics: whole blocks constant, or the groups not refined held.
  size_t free_camera_blocks = 0;
  for (CameraId id : used_cameras) {
    Camera& cam = rec->cameras().at(id);
    std::vector<int> focal, pp, extra, held;
    IntrinsicGroups(cam.model, &focal, &pp, &extra);
    if (!options.refine_focal_length)
      held.insert(held.end(), focal.begin(), focal.end());
    if (!options.refine_principal_point)
      held.insert(held.end(), pp.begin(), pp.end());
    if (!options.refine_extra_params)
      held.insert(held.end(), extra.begin(), extra.end());
    const int n = static_cast<int>(cam.params.size());
    if (constant_cameras.count(id) > 0 || static_cast<int>(held.size()) == n) {
      problem.SetParameterBlockConstant(cam.params.data());
    } else {
      if (!held.empty())
        problem.SetManifold(cam.params.data(),
                            new ceres::SubsetManifold(n, held));
      ++free_camera_blocks;
    }
  }

  size_t free_points = 0;
  for (Point3DId id : used_points) {
    if (constant_points.count(id) > 0) {
      problem.SetParameterBlockConstant(rec->points3D().at(id).xyz.data());
    } else {
      ++free_points;
    }
  }

  const bool schur =
      free_points > 0 && free_pose_blocks + free_camera_blocks > 0;
  const internal::SolverChoice choice =
      internal::ChooseSolver(options.solver, used_images.size(), schur);
  const int threads = ResolveThreads(options.num_threads, observations.size());
  internal::ProgressCallback callback("bundle adjustment", options.cancelled);
  ceres::Solver::Options solver_options =
      internal::MakeSolverOptions(options, choice, threads, &callback);
  if (schur) {
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    for (Point3DId id : used_points) {
      if (constant_points.count(id) == 0)
        ordering->AddElementToGroup(rec->points3D().at(id).xyz.data(), 0);
    }
    for (ImageId id : used_images) {
      Image& im = rec->images().at(id);
      if (options.refine_extrinsics && constant_poses.count(id) == 0) {
        ordering->AddElementToGroup(im.cam_from_world.rotation.coeffs().data(),
                                    1);
        ordering->AddElementToGroup(im.cam_from_world.translation.data(), 1);
      }
    }
    for (CameraId id : used_cameras) {
      double* params = rec->cameras().at(id).params.data();
      if (!problem.IsParameterBlockConstant(params))
        ordering->AddElementToGroup(params, 1);
    }
    solver_options.linear_solver_ordering = ordering;
  }
  std::string why;
  if (!solver_options.IsValid(&why))
    return Internal("bundle adjustment: Ceres options: " + why);

  report.num_residuals = observations.size();
  report.num_images = used_images.size();
  report.num_points = used_points.size();
  report.solver = choice.name;
  report.num_threads = threads;
  report.initial_rms_px = RmsPx(observations);

  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  if (callback.was_cancelled())
    return Cancelled("bundle adjustment interrupted");

  internal::FillReport(summary, &report);

  for (ImageId id : used_images) {
    if (options.refine_extrinsics && constant_poses.count(id) == 0) {
      rec->images().at(id).cam_from_world.rotation.normalize();
    }
  }
  report.final_rms_px = RmsPx(observations);
  UpdatePointErrors(rec, used_points);
  spdlog::debug(
      "bundle adjustment: {} images, {} points, {} observations; cost {:.6g} "
      "-> {:.6g}, rms {:.4f} -> "
      "{:.4f} px; {} iterations, {:.3f} s, {}, {} threads; {}",
      report.num_images, report.num_points, report.num_residuals,
      report.initial_cost, report.final_cost, report.initial_rms_px,
      report.final_rms_px, report.iterations, report.time_s, report.solver,
      threads, report.termination);
  return report;
}

}  // namespace percept::optim
