// PFH (PFHEstimation) and 3D shape context with a unique local reference
// frame (UniqueShapeContext, Tombari et al. 2010) through PCL, on keypoints
// with the full surface as search surface. A translation unit of its own:
// each PCL feature family costs about 20 s and 1 GB to compile.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <pcl/console/print.h>
#include <pcl/features/pfh.h>
#include <pcl/features/usc.h>

#include "pcl_convert.h"
#include "pcl_descriptors.h"

namespace percept::recognition3d::internal {

Status ComputeMorePclDescriptors(const Eigen::Matrix3Xf& surface, const Eigen::Matrix3Xf& normals,
                                 const std::vector<int>& keypoints,
                                 const DescriptorOptions& options, Descriptors* out) {
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  const auto surface_pcl = ToPcl(surface);
  Eigen::Matrix3Xf kp(3, static_cast<Eigen::Index>(keypoints.size()));
  for (size_t i = 0; i < keypoints.size(); ++i) kp.col(static_cast<Eigen::Index>(i)) = surface.col(keypoints[i]);
  const auto keypoints_pcl = ToPcl(kp);
  const int dim = DescriptorSize(options);
  out->values.resize(dim, static_cast<Eigen::Index>(keypoints.size()));
  out->valid.assign(keypoints.size(), 0);
  if (keypoints.empty()) return Status::Ok();
  auto fill = [&](size_t i, const float* h) {
    out->values.col(static_cast<Eigen::Index>(i)) = Eigen::Map<const Eigen::VectorXf>(h, dim);
    out->valid[i] = Usable(h, dim);
  };
  if (options.type == DescriptorType::kPfh) {
    pcl::PFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::PFHSignature125> est;
    est.setRadiusSearch(options.radius);
    est.setInputCloud(keypoints_pcl);
    est.setInputNormals(NormalsToPcl(normals));
    est.setSearchSurface(surface_pcl);
    pcl::PointCloud<pcl::PFHSignature125> pfh;
    est.compute(pfh);
    if (pfh.size() != keypoints.size()) {
      return Internal("PFH: PCL returned " + std::to_string(pfh.size()) + " descriptors for " +
                      std::to_string(keypoints.size()) + " keypoints");
    }
    for (size_t i = 0; i < pfh.size(); ++i) fill(i, pfh[i].histogram);
    return Status::Ok();
  }
  if (options.type == DescriptorType::kShapeContext) {
    pcl::UniqueShapeContext<pcl::PointXYZ, pcl::UniqueShapeContext1960, pcl::ReferenceFrame> est;
    est.setRadiusSearch(options.radius);
    est.setMinimalRadius(options.radius / 10);
    est.setPointDensityRadius(options.radius / 5);
    est.setLocalRadius(options.radius);
    est.setInputCloud(keypoints_pcl);
    est.setSearchSurface(surface_pcl);
    pcl::PointCloud<pcl::UniqueShapeContext1960> usc;
    est.compute(usc);
    if (usc.size() != keypoints.size()) {
      return Internal("3D shape context: PCL returned " + std::to_string(usc.size()) +
                      " descriptors for " + std::to_string(keypoints.size()) + " keypoints");
    }
    for (size_t i = 0; i < usc.size(); ++i) fill(i, usc[i].descriptor);
    return Status::Ok();
  }
  return Internal("ComputeMorePclDescriptors: not a PFH or shape-context request");
}

}  // namespace percept::recognition3d::internal
