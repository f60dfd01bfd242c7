// Synthetic scenes with exact ground truth for the optim tests: points in a
// cube around the origin, cameras on a ring looking at it, and noise-free
// observations computed with the camera model under test.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

#include "percept/core/camera.h"
#include "percept/core/reconstruction.h"

namespace percept::test {

// Pinhole-like parameters for a 640x480 image with mild distortion.
inline std::vector<double> DefaultParams(CameraModelId model,
                                         double focal = 500.0) {
  switch (model) {
    case CameraModelId::kSimplePinhole:
      return {focal, 320, 240};
    case CameraModelId::kPinhole:
      return {focal, focal * 1.02, 320, 240};
    case CameraModelId::kSimpleRadial:
      return {focal, 320, 240, -0.05};
    case CameraModelId::kRadial:
      return {focal, 320, 240, -0.05, 0.01};
    case CameraModelId::kOpenCV:
      return {focal, focal * 1.02, 320, 240, -0.05, 0.01, 0.001, -0.0005};
  }
  return {};
}

// cam_from_world for a camera at `center` looking at the origin (y down).
inline Rigid3 LookAtOrigin(const Eigen::Vector3d& center) {
  const Eigen::Vector3d z = (-center).normalized();
  Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z);
  if (x.norm() < 1e-6) x = Eigen::Vector3d::UnitX();
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.row(0) = x;
  r.row(1) = y;
  r.row(2) = z;
  const Eigen::Quaterniond q(r);
  return Rigid3(q.normalized(), -(r * center));
}

struct SceneOptions {
  CameraModelId model = CameraModelId::kPinhole;
  int num_cameras = 2;  // intrinsics blocks, shared round-robin by the images
  int num_images = 8;
  int num_points = 150;
  uint64_t seed = 7;
};

// Every point is observed by every image in which it projects inside the
// image (all do, for these settings).
inline Reconstruction MakeScene(const SceneOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> coord(-1.0, 1.0);
  Reconstruction rec;
  for (int c = 0; c < o.num_cameras; ++c) {
    Camera cam;
    cam.id = CameraId(static_cast<uint32_t>(c + 1));
    cam.model = o.model;
    cam.width = 640;
    cam.height = 480;
    cam.params = DefaultParams(o.model, 500.0 + 40.0 * c);
    rec.cameras().Insert(cam.id, cam);
  }
  for (int i = 0; i < o.num_images; ++i) {
    Image im;
    im.id = ImageId(static_cast<uint32_t>(i + 1));
    im.camera_id = CameraId(static_cast<uint32_t>(i % o.num_cameras + 1));
    im.name = "image" + std::to_string(i + 1) + ".png";
    const double a =
        2.0 * M_PI * i / o.num_images * 0.5 - 0.8;  // an arc of 180 degrees
    const Eigen::Vector3d center(6.0 * std::sin(a), 0.8 * std::cos(3.0 * a),
                                 -6.0 * std::cos(a));
    im.cam_from_world = LookAtOrigin(center);
    rec.images().Insert(im.id, im);
  }
  for (int j = 0; j < o.num_points; ++j) {
    Point3D p;
    p.id = Point3DId(static_cast<uint64_t>(j + 1));
    p.xyz = Eigen::Vector3d(coord(rng), coord(rng), coord(rng));
    for (Image& im : rec.images()) {
      const Camera& cam = rec.cameras().at(im.camera_id);
      const Eigen::Vector3d pc = im.cam_from_world * p.xyz;
      Eigen::Vector2d px;
      if (!Project(cam.model, cam.params.data(), pc.data(), px.data()))
        continue;
      if (px.x() < 0 || px.y() < 0 || px.x() > cam.width || px.y() > cam.height)
        continue;
      Point2D p2;
      p2.xy = px;
      p2.point3D_id = p.id;
      p.track.push_back({im.id, static_cast<uint32_t>(im.points2D.size())});
      im.points2D.push_back(p2);
    }
    rec.points3D().Insert(p.id, p);
  }
  return rec;
}

// A rotation by a small random angle (radians, about a random axis).
inline Eigen::Quaterniond SmallRotation(std::mt19937_64& rng, double angle) {
  std::normal_distribution<double> n(0.0, 1.0);
  const Eigen::Vector3d axis =
      Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis));
}

}  // namespace percept::test
