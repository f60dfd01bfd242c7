#include "percept/core/reconstruction.h"

#include <string>

namespace percept {

size_t Image::NumPoints3D() const {
  size_t n = 0;
  for (const Point2D& p : points2D) n += p.HasPoint3D() ? 1 : 0;
  return n;
}

const Image* Reconstruction::FindImageByName(const std::string& name) const {
  for (const Image& image : images_) {
    if (image.name == name) return &image;
  }
  return nullptr;
}

size_t Reconstruction::NumObservations() const {
  size_t n = 0;
  for (const Image& image : images_) n += image.NumPoints3D();
  return n;
}

double Reconstruction::MeanObservationsPerImage() const {
  if (images_.empty()) return 0.0;
  return static_cast<double>(NumObservations()) / static_cast<double>(images_.size());
}

double Reconstruction::MeanTrackLength() const {
  if (points3D_.empty()) return 0.0;
  size_t n = 0;
  for (const Point3D& p : points3D_) n += p.track.size();
  return static_cast<double>(n) / static_cast<double>(points3D_.size());
}

double Reconstruction::MeanReprojectionError() const {
  double sum = 0.0;
  size_t n = 0;
  for (const Point3D& p : points3D_) {
    if (p.error >= 0.0) {
      sum += p.error;
      ++n;
    }
  }
  return n == 0 ? 0.0 : sum / static_cast<double>(n);
}

Status Reconstruction::Check() const {
  for (const Image& image : images_) {
    if (!cameras_.Contains(image.camera_id)) {
      return FailedPrecondition("image " + std::to_string(image.id.value()) + " ('" +
                                image.name + "') refers to camera " +
                                std::to_string(image.camera_id.value()) +
                                ", which is not in the model");
    }
    for (size_t i = 0; i < image.points2D.size(); ++i) {
      const Point2D& p = image.points2D[i];
      if (p.HasPoint3D() && !points3D_.Contains(p.point3D_id)) {
        return FailedPrecondition("image " + std::to_string(image.id.value()) +
                                  " keypoint " + std::to_string(i) + " refers to point " +
                                  std::to_string(p.point3D_id.value()) +
                                  ", which is not in the model");
      }
    }
  }
  for (const Point3D& point : points3D_) {
    for (const TrackElement& el : point.track) {
      const Image* image = images_.Find(el.image_id);
      const std::string where = "point " + std::to_string(point.id.value()) + ": track element (" +
                                std::to_string(el.image_id.value()) + ", " +
                                std::to_string(el.point2D_idx) + ")";
      if (image == nullptr) return FailedPrecondition(where + " names a missing image");
      if (el.point2D_idx >= image->points2D.size()) {
        return FailedPrecondition(where + " is past the image's " +
                                  std::to_string(image->points2D.size()) + " keypoints");
      }
      if (image->points2D[el.point2D_idx].point3D_id != point.id) {
        return FailedPrecondition(where + " names a keypoint that does not see this point");
      }
    }
  }
  return Status::Ok();
}

}  // namespace percept
