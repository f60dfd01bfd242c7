// Global descriptors: VFH through PCL (VFHEstimation, with its defaults:
// normalised bins, no size component), CVFH through PCL (CVFHEstimation; the
// only translation unit that includes PCL's VFH and CVFH headers) and our
// ESF (esf.cc).
#include <cmath>
#include <string>
#include <vector>

#include <pcl/features/cvfh.h>
#include <pcl/features/vfh.h>
#include <pcl/search/kdtree.h>

#include "esf.h"
#include "pcl_convert.h"
#include "pcl_descriptors.h"
#include "percept/cloud/kdtree.h"
#include "percept/recognition3d/global.h"
#include "percept/recognition3d/keypoints.h"

namespace percept::recognition3d {
namespace {

// CVFH's smooth regions (global.h). PCL leaves the normals' curvature to the
// caller (pcl::Normal's is 0 unless set, which would let every point into
// the regions): it is our surface variation (smallest eigenvalue over the
// sum) of the points within the normal radius. PCL's CVFHEstimation puts the
// viewpoint at the origin (the normals it recomputes face the origin, and its
// VFH is given no viewpoint): the cloud is described relative to the
// viewpoint, and the centroids moved back.
StatusOr<GlobalDescriptors> Cvfh(const PointSet& cloud, const Eigen::Vector3d& viewpoint, double voxel) {
  const double radius = 3 * voxel;
  const Eigen::Matrix3Xf positions = (cloud.positions.colwise() - viewpoint).cast<float>();
  const auto points = internal::ToPcl(positions);
  const auto normals = internal::NormalsToPcl(cloud.normals);
  const cloud::KdTree tree(cloud.positions);
  std::vector<int> idx;
  std::vector<double> d2;
  for (size_t i = 0; i < cloud.size(); ++i) {
    tree.Radius(cloud.positions.col(static_cast<Eigen::Index>(i)), radius, &idx, &d2);
    (*normals)[i].curvature = static_cast<float>(SurfaceVariation(cloud.positions, idx));
  }
  pcl::CVFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::VFHSignature308> cvfh;
  cvfh.setInputCloud(points);
  cvfh.setInputNormals(normals);
  cvfh.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
  cvfh.setViewPoint(0, 0, 0);
  cvfh.setClusterTolerance(static_cast<float>(radius));
  cvfh.setRadiusNormals(static_cast<float>(radius));
  cvfh.setEPSAngleThreshold(0.125f);
  cvfh.setCurvatureThreshold(0.03f);
  cvfh.setMinPoints(50);
  cvfh.setNormalizeBins(true);
  pcl::PointCloud<pcl::VFHSignature308> signatures;
  cvfh.compute(signatures);
  // The regions' centroids and mean normals, in the signatures' order; with
  // no region PCL describes the whole cloud about its centroid and gives no
  // normal.
  std::vector<Eigen::Vector3f, Eigen::aligned_allocator<Eigen::Vector3f>> centroids, region_normals;
  cvfh.getCentroidClusters(centroids);
  cvfh.getCentroidNormalClusters(region_normals);
  const Eigen::Vector3f mean_normal = cloud.normals.rowwise().mean().normalized();
  std::vector<int> usable;
  for (size_t r = 0; r < signatures.size() && r < centroids.size(); ++r) {
    if (internal::Usable(signatures[r].histogram, 308)) usable.push_back(static_cast<int>(r));
  }
  if (usable.empty()) {
    return FailedPrecondition("global descriptor: CVFH gave no finite histogram (degenerate cloud)");
  }
  GlobalDescriptors out;
  const auto n = static_cast<Eigen::Index>(usable.size());
  out.values.resize(308, n);
  out.centroids.resize(3, n);
  out.normals.resize(3, n);
  for (Eigen::Index c = 0; c < n; ++c) {
    const auto r = static_cast<size_t>(usable[static_cast<size_t>(c)]);
    out.values.col(c) = Eigen::Map<const Eigen::VectorXf>(signatures[r].histogram, 308);
    out.centroids.col(c) = (centroids[r].cast<double>() + viewpoint).cast<float>();
    out.normals.col(c) = r < region_normals.size() ? region_normals[r] : mean_normal;
  }
  return out;
}

// Every global descriptor needs at least 10 points.
Status CheckEnoughPoints(const PointSet& cloud) {
  if (cloud.size() >= 10) return Status::Ok();
  return FailedPrecondition("global descriptor: " + std::to_string(cloud.size()) + " points, need at least 10");
}

}  // namespace

StatusOr<GlobalDescriptorType> GlobalDescriptorTypeFromName(const std::string& name) {
  if (name == "vfh") return GlobalDescriptorType::kVfh;
  if (name == "esf") return GlobalDescriptorType::kEsf;
  if (name == "cvfh") return GlobalDescriptorType::kCvfh;
  return InvalidArgument("unknown global descriptor '" + name + "' (expected vfh, esf or cvfh)");
}

const char* GlobalDescriptorTypeName(GlobalDescriptorType type) {
  switch (type) {
    case GlobalDescriptorType::kVfh: return "vfh";
    case GlobalDescriptorType::kEsf: return "esf";
    case GlobalDescriptorType::kCvfh: return "cvfh";
  }
  return "?";
}

int GlobalDescriptorSize(GlobalDescriptorType type) {
  switch (type) {
    case GlobalDescriptorType::kVfh: return 308;
    case GlobalDescriptorType::kEsf: return 640;
    case GlobalDescriptorType::kCvfh: return 308;
  }
  return 0;
}

StatusOr<Eigen::VectorXf> ComputeGlobalDescriptor(const PointSet& cloud, GlobalDescriptorType type,
                                                  const Eigen::Vector3d& viewpoint) {
  PERCEPT_RETURN_IF_ERROR(CheckEnoughPoints(cloud));
  if (type == GlobalDescriptorType::kCvfh) {
    return InvalidArgument("global descriptor: CVFH gives one descriptor per smooth region "
                           "(ComputeGlobalDescriptors)");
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
    case GlobalDescriptorType::kCvfh:
      break;  // above
  }
  if (!internal::Usable(out.data(), static_cast<int>(out.size()))) {
    return FailedPrecondition("global descriptor: the histogram is not finite (degenerate cloud)");
  }
  return out;
}

StatusOr<GlobalDescriptors> ComputeGlobalDescriptors(const PointSet& cloud, GlobalDescriptorType type,
                                                     const Eigen::Vector3d& viewpoint, double voxel) {
  if (type != GlobalDescriptorType::kCvfh) {
    GlobalDescriptors out;
    PERCEPT_ASSIGN_OR_RETURN(Eigen::VectorXf one, ComputeGlobalDescriptor(cloud, type, viewpoint));
    out.values = one;
    out.centroids = cloud.positions.rowwise().mean().cast<float>();
    out.normals = Eigen::Vector3f::Zero();
    if (type == GlobalDescriptorType::kVfh) {
      out.normals = cloud.normals.rowwise().mean().normalized();
    }
    return out;
  }
  PERCEPT_RETURN_IF_ERROR(CheckEnoughPoints(cloud));
  if (!cloud.HasNormals()) return InvalidArgument("global descriptor: CVFH needs normals");
  if (!(voxel > 0)) return InvalidArgument("global descriptor: CVFH needs the cloud's voxel (> 0)");
  return Cvfh(cloud, viewpoint, voxel);
}

}  // namespace percept::recognition3d
