// Harris 3D keypoints through PCL (HarrisKeypoint3D, the Harris response of
// the normals' covariance within the radius, non-maximum suppression, no
// refinement so that keypoints stay input points). The only translation
// unit that includes PCL's keypoint headers.
#include <algorithm>
#include <vector>

#include <pcl/console/print.h>
#include <pcl/keypoints/harris_3d.h>

#include "pcl_convert.h"
#include "pcl_keypoints.h"

namespace percept::recognition3d::internal {

StatusOr<std::vector<int>> HarrisKeypoints(const Eigen::Matrix3Xf& points,
                                           const Eigen::Matrix3Xf& normals, double radius,
                                           double threshold, int threads) {
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  pcl::HarrisKeypoint3D<pcl::PointXYZ, pcl::PointXYZI, pcl::Normal> harris(
      pcl::HarrisKeypoint3D<pcl::PointXYZ, pcl::PointXYZI, pcl::Normal>::HARRIS,
      static_cast<float>(radius), static_cast<float>(threshold));
  harris.setInputCloud(ToPcl(points));
  harris.setNormals(NormalsToPcl(normals));
  harris.setNonMaxSupression(true);
  harris.setRefine(false);
  harris.setNumberOfThreads(static_cast<unsigned>(std::max(0, threads)));
  pcl::PointCloud<pcl::PointXYZI> out;
  harris.compute(out);
  const pcl::PointIndicesConstPtr indices = harris.getKeypointsIndices();
  if (!indices) return InvalidArgument("keypoints: Harris 3D returned no indices");
  std::vector<int> kept(indices->indices.begin(), indices->indices.end());
  std::sort(kept.begin(), kept.end());
  kept.erase(std::unique(kept.begin(), kept.end()), kept.end());
  return kept;
}

}  // namespace percept::recognition3d::internal
