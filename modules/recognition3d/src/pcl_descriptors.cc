// SHOT and FPFH through PCL (SHOTEstimationOMP with its SHOT local
// reference frames: DescriptorOptions::pcl_shot, for comparison with ours in
// shot.cc; FPFHEstimationOMP), on keypoints with the full surface
// as search surface.
#include "pcl_descriptors.h"

#include "pcl_convert.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <pcl/console/print.h>
#include <pcl/features/fpfh_omp.h>
#include <pcl/features/shot_omp.h>

namespace percept::recognition3d::internal {

bool Usable(const float* h, int n) {
  float sum = 0;
  for (int b = 0; b < n; ++b) {
    if (!std::isfinite(h[b])) return false;
    sum += std::abs(h[b]);
  }
  return sum > 0;
}

Status ComputePclDescriptors(const Eigen::Matrix3Xf& surface, const Eigen::Matrix3Xf& normals,
                             const std::vector<int>& keypoints, const DescriptorOptions& options,
                             Descriptors* out) {
  // PCL prints one line per keypoint whose SHOT frame is undefined (too few
  // or coplanar-symmetric neighbours); those are marked invalid below.
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  const auto surface_pcl = ToPcl(surface);
  const auto normals_pcl = NormalsToPcl(normals);
  Eigen::Matrix3Xf kp(3, static_cast<Eigen::Index>(keypoints.size()));
  for (size_t i = 0; i < keypoints.size(); ++i) kp.col(static_cast<Eigen::Index>(i)) = surface.col(keypoints[i]);
  const auto keypoints_pcl = ToPcl(kp);
  const unsigned threads = static_cast<unsigned>(std::max(0, options.threads));
  const int dim = DescriptorSize(options);
  out->values.resize(dim, static_cast<Eigen::Index>(keypoints.size()));
  out->valid.assign(keypoints.size(), 0);
  if (keypoints.empty()) return Status::Ok();

  if (options.type == DescriptorType::kShot) {
    pcl::SHOTEstimationOMP<pcl::PointXYZ, pcl::Normal, pcl::SHOT352, pcl::ReferenceFrame> est(
        threads);
    est.setRadiusSearch(options.radius);
    est.setInputCloud(keypoints_pcl);
    est.setInputNormals(normals_pcl);
    est.setSearchSurface(surface_pcl);
    pcl::PointCloud<pcl::SHOT352> shot;
    est.compute(shot);
    if (shot.size() != keypoints.size()) {
      return Internal("SHOT: PCL returned " + std::to_string(shot.size()) + " descriptors for " +
                      std::to_string(keypoints.size()) + " keypoints");
    }
    out->frames.resize(9, static_cast<Eigen::Index>(keypoints.size()));
    for (size_t i = 0; i < shot.size(); ++i) {
      const auto c = static_cast<Eigen::Index>(i);
      out->values.col(c) = Eigen::Map<const Eigen::VectorXf>(shot[i].descriptor, dim);
      // PCL's rf holds the x, y, z axes one after another (rows of local
      // from world): as columns of world from local they are the same 9
      // numbers.
      out->frames.col(c) = Eigen::Map<const Eigen::Matrix<float, 9, 1>>(shot[i].rf);
      out->valid[i] = Usable(shot[i].descriptor, dim) && out->frames.col(c).allFinite();
    }
  } else {
    pcl::FPFHEstimationOMP<pcl::PointXYZ, pcl::Normal, pcl::FPFHSignature33> est(threads);
    est.setRadiusSearch(options.radius);
    est.setInputCloud(keypoints_pcl);
    est.setInputNormals(normals_pcl);
    est.setSearchSurface(surface_pcl);
    pcl::PointCloud<pcl::FPFHSignature33> fpfh;
    est.compute(fpfh);
    if (fpfh.size() != keypoints.size()) {
      return Internal("FPFH: PCL returned " + std::to_string(fpfh.size()) + " descriptors for " +
                      std::to_string(keypoints.size()) + " keypoints");
    }
    for (size_t i = 0; i < fpfh.size(); ++i) {
      out->values.col(static_cast<Eigen::Index>(i)) =
          Eigen::Map<const Eigen::VectorXf>(fpfh[i].histogram, dim);
      out->valid[i] = Usable(fpfh[i].histogram, dim);
    }
  }
  return Status::Ok();
}

}  // namespace percept::recognition3d::internal
