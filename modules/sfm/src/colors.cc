#include "percept/sfm/colors.h"

#include <cmath>
#include <unordered_map>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace percept::sfm {

Status ColorPoints(const std::map<ImageId, std::string>& image_paths, Reconstruction* rec) {
  std::unordered_map<Point3DId, Eigen::Vector4d> sum;  // r, g, b, count
  for (const Image& im : rec->images()) {
    auto it = image_paths.find(im.id);
    if (it == image_paths.end())
      return InvalidArgument("colours: no file given for image " + im.name);
    cv::Mat bgr;
    try {
      bgr = cv::imread(it->second, cv::IMREAD_COLOR);
    } catch (const cv::Exception& e) {
      return IoError(it->second + ": cannot read the image for point colours: " + e.what());
    }
    if (bgr.empty()) return IoError(it->second + ": cannot read the image for point colours");
    for (const Point2D& p : im.points2D) {
      if (!p.HasPoint3D()) continue;
      // COLMAP convention: pixel centres at +0.5.
      const double x = p.xy.x() - 0.5, y = p.xy.y() - 0.5;
      const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
      if (x0 < 0 || y0 < 0 || x0 + 1 >= bgr.cols || y0 + 1 >= bgr.rows) continue;
      const double fx = x - x0, fy = y - y0;
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
          const cv::Vec3b v = bgr.at<cv::Vec3b>(y0 + dy, x0 + dx);
          const double w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy);
          c += w * Eigen::Vector3d(v[2], v[1], v[0]);
        }
      }
      Eigen::Vector4d& s = sum[p.point3D_id];
      if (s.w() == 0) s.setZero();
      s.head<3>() += c;
      s.w() += 1;
    }
  }
  for (Point3D& p : rec->points3D()) {
    auto it = sum.find(p.id);
    if (it == sum.end() || it->second.w() == 0) continue;
    const Eigen::Vector3d c = it->second.head<3>() / it->second.w();
    for (int k = 0; k < 3; ++k)
      p.color[static_cast<size_t>(k)] =
          static_cast<uint8_t>(std::clamp(std::lround(c[k]), 0L, 255L));
  }
  return Status::Ok();
}

}  // namespace percept::sfm
