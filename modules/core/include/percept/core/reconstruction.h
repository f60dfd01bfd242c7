// The sparse model: cameras, images (pose, keypoints, which keypoint sees
// which point) and 3D points (xyz, colour, error, track). Element order is
// kept as inserted so that COLMAP files are written back byte for byte.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/camera.h"
#include "percept/core/ids.h"
#include "percept/core/indexed_map.h"
#include "percept/core/pose.h"
#include "percept/core/status.h"

namespace percept {

struct Point2D {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();
  Point3DId point3D_id;  // invalid when the keypoint sees no 3D point
  bool HasPoint3D() const { return point3D_id.IsValid(); }
};

struct Image {
  ImageId id;
  CameraId camera_id;
  std::string name;
  Rigid3 cam_from_world;
  std::vector<Point2D> points2D;

  size_t NumPoints3D() const;
};

struct TrackElement {
  ImageId image_id;
  uint32_t point2D_idx = 0;
};

struct Point3D {
  Point3DId id;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  std::array<uint8_t, 3> color{{0, 0, 0}};
  double error = -1.0;  // mean reprojection error in pixels; -1 if unknown
  std::vector<TrackElement> track;
};

class Reconstruction {
 public:
  IndexedMap<CameraId, Camera>& cameras() { return cameras_; }
  const IndexedMap<CameraId, Camera>& cameras() const { return cameras_; }
  IndexedMap<ImageId, Image>& images() { return images_; }
  const IndexedMap<ImageId, Image>& images() const { return images_; }
  IndexedMap<Point3DId, Point3D>& points3D() { return points3D_; }
  const IndexedMap<Point3DId, Point3D>& points3D() const { return points3D_; }

  const Image* FindImageByName(const std::string& name) const;

  // Total observations (keypoints that see a 3D point) over all images.
  size_t NumObservations() const;
  // As COLMAP computes them for the text headers (0 when empty).
  double MeanObservationsPerImage() const;
  double MeanTrackLength() const;
  double MeanReprojectionError() const;

  // Referential integrity: every image's camera exists, every track element
  // names an existing image and keypoint that points back to the 3D point.
  Status Check() const;

 private:
  IndexedMap<CameraId, Camera> cameras_;
  IndexedMap<ImageId, Image> images_;
  IndexedMap<Point3DId, Point3D> points3D_;
};

}  // namespace percept
