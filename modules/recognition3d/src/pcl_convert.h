// Private: our matrices as PCL clouds, for the translation units that call
// PCL's feature estimators (pcl_descriptors.cc, pcl_global_descriptors.cc).
#pragma once

#include <Eigen/Core>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

namespace percept::recognition3d::internal {

inline pcl::PointCloud<pcl::PointXYZ>::Ptr ToPcl(const Eigen::Matrix3Xf& points) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->resize(static_cast<size_t>(points.cols()));
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    (*cloud)[static_cast<size_t>(i)].getVector3fMap() = points.col(i);
  }
  cloud->width = static_cast<uint32_t>(points.cols());
  cloud->height = 1;
  return cloud;
}

inline pcl::PointCloud<pcl::Normal>::Ptr NormalsToPcl(const Eigen::Matrix3Xf& normals) {
  pcl::PointCloud<pcl::Normal>::Ptr cloud(new pcl::PointCloud<pcl::Normal>);
  cloud->resize(static_cast<size_t>(normals.cols()));
  for (Eigen::Index i = 0; i < normals.cols(); ++i) {
    (*cloud)[static_cast<size_t>(i)].getNormalVector3fMap() = normals.col(i);
  }
  cloud->width = static_cast<uint32_t>(normals.cols());
  cloud->height = 1;
  return cloud;
}

}  // namespace percept::recognition3d::internal
