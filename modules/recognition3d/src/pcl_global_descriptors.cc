// Global descriptors: VFH through PCL (VFHEstimation, with its defaults:
// normalised bins, no size component; the only translation unit that
// includes PCL's VFH headers) and our ESF (esf.cc).
#include <cmath>
#include <string>

#include <pcl/features/vfh.h>
#include <pcl/search/kdtree.h>

#include "esf.h"
#include "pcl_convert.h"
#include "pcl_descriptors.h"
#include "percept/recognition3d/global.h"

namespace percept::recognition3d {

StatusOr<GlobalDescriptorType> GlobalDescriptorTypeFromName(const std::string& name) {
  if (name == "vfh") return GlobalDescriptorType::kVfh;
  if (name == "esf") return GlobalDescriptorType::kEsf;
  return InvalidArgument("unknown global descriptor '" + name + "' (expected vfh or esf)");
}

const char* GlobalDescriptorTypeName(GlobalDescriptorType type) {
  switch (type) {
    case GlobalDescriptorType::kVfh: return "vfh";
    case GlobalDescriptorType::kEsf: return "esf";
  }
  return "?";
}

int GlobalDescriptorSize(GlobalDescriptorType type) {
  switch (type) {
    case GlobalDescriptorType::kVfh: return 308;
    case GlobalDescriptorType::kEsf: return 640;
  }
  return 0;
}

StatusOr<Eigen::VectorXf> ComputeGlobalDescriptor(const PointSet& cloud, GlobalDescriptorType type,
                                                  const Eigen::Vector3d& viewpoint) {
  if (cloud.size() < 10) {
    return FailedPrecondition("global descriptor: " + std::to_string(cloud.size()) +
                              " points, need at least 10");
  }
  if (type == GlobalDescriptorType::kEsf) {
    if (!cloud.positions.allFinite()) {
      return InvalidArgument("global descriptor: ESF needs finite positions");
    }
    return internal::ComputeEsf(cloud.positions);
  }
  if (!cloud.HasNormals()) return InvalidArgument("global descriptor: VFH needs normals");
  const Eigen::Matrix3Xf positions = cloud.positions.cast<float>();
  const auto points = internal::ToPcl(positions);
  const auto normals = internal::NormalsToPcl(cloud.normals);
  Eigen::VectorXf out(GlobalDescriptorSize(type));
  switch (type) {
    case GlobalDescriptorType::kVfh: {
      pcl::VFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::VFHSignature308> vfh;
      vfh.setInputCloud(points);
      vfh.setInputNormals(normals);
      vfh.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
      vfh.setViewPoint(static_cast<float>(viewpoint.x()), static_cast<float>(viewpoint.y()),
                       static_cast<float>(viewpoint.z()));
      pcl::PointCloud<pcl::VFHSignature308> signature;
      vfh.compute(signature);
      if (signature.size() != 1) return FailedPrecondition("global descriptor: VFH gave no histogram");
      for (int b = 0; b < 308; ++b) out(b) = signature[0].histogram[b];
      break;
    }
    case GlobalDescriptorType::kEsf:
      break;  // above
  }
  if (!internal::Usable(out.data(), static_cast<int>(out.size()))) {
    return FailedPrecondition("global descriptor: the histogram is not finite (degenerate cloud)");
  }
  return out;
}

}  // namespace percept::recognition3d
