// Min-cut segmentation through PCL (the only translation unit including
// PCL's segmentation headers).
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/min_cut_segmentation.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "percept/cloud/kdtree.h"
#include "percept/cloud/segment.h"
#include "percept/core/strings.h"
#include "segment_internal.h"

namespace percept::cloud {

Status MinCutOptions::Check() const {
  if (!seed.allFinite()) return InvalidArgument("min-cut seed: expected a finite point");
  if (!up.allFinite() || up.norm() < 1e-12) {
    return InvalidArgument("min-cut up axis: expected a finite, non-zero vector");
  }
  if (!(radius > 0) || !std::isfinite(radius)) {
    return InvalidArgument("min-cut radius: expected a finite number > 0, got " + FormatNumber(radius));
  }
  if (!(sigma >= 0) || !std::isfinite(sigma)) {
    return InvalidArgument("min-cut sigma: expected a finite number >= 0 (0: automatic), got " +
                           FormatNumber(sigma));
  }
  if (k < 2) return InvalidArgument("min-cut k: expected at least 2 neighbours, got " + std::to_string(k));
  if (!(source_weight > 0) || !std::isfinite(source_weight)) {
    return InvalidArgument("min-cut source_weight: expected a finite number > 0, got " +
                           FormatNumber(source_weight));
  }
  return Status::Ok();
}

StatusOr<MinCutResult> MinCutSegment(const PointSet& points, const MinCutOptions& options,
                                     const std::vector<int>& candidates) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  const std::vector<int> idx = internal::FiniteIndices(points, candidates);
  if (idx.size() < static_cast<size_t>(options.k) + 1) {
    return FailedPrecondition("min-cut needs at least " + std::to_string(options.k + 1) +
                              " finite points, got " + std::to_string(idx.size()));
  }
  // Coordinates centred on the seed with `up` along z: PCL measures the
  // background penalty in x and y.
  const Eigen::Matrix3d rot =
      Eigen::Quaterniond::FromTwoVectors(options.up.normalized(), Eigen::Vector3d::UnitZ())
          .toRotationMatrix();
  const Eigen::Vector3d seed_local = options.seed - points.origin;
  Eigen::Matrix3Xd local(3, static_cast<Eigen::Index>(idx.size()));
  for (size_t j = 0; j < idx.size(); ++j) {
    local.col(static_cast<Eigen::Index>(j)) = rot * (points.positions.col(idx[j]) - seed_local);
  }
  MinCutResult result;
  result.sigma = options.sigma;
  if (result.sigma == 0) {
    // Three times the median distance to the nearest other point: the k
    // nearest neighbours lie at about one to three such distances, so that
    // their edges weigh exp(-1/9) to exp(-1). (On a box on a table, 2.9 mm
    // spacing, radius 0.2: sigma 1x gives precision 0.92 / recall 1.00, 2x
    // 0.95 / 1.00, 3x 0.98 / 0.98, 3.4x 0.99 / 0.97, 7x 1.00 / 0.83.)
    const KdTree tree(local);
    std::vector<double> nearest(idx.size());
    std::vector<int> nn;
    std::vector<double> d2;
    for (size_t j = 0; j < idx.size(); ++j) {
      tree.Knn(local.col(static_cast<Eigen::Index>(j)), 2, &nn, &d2);
      nearest[j] = d2.size() > 1 ? std::sqrt(d2[1]) : 0.0;
    }
    std::nth_element(nearest.begin(), nearest.begin() + static_cast<std::ptrdiff_t>(nearest.size() / 2),
                     nearest.end());
    result.sigma = 3 * nearest[nearest.size() / 2];
    if (!(result.sigma > 0)) {
      return FailedPrecondition("min-cut: the points coincide (median nearest-neighbour distance 0); "
                                "give sigma");
    }
  }

  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->resize(idx.size());
  for (size_t j = 0; j < idx.size(); ++j) {
    const Eigen::Vector3d& q = local.col(static_cast<Eigen::Index>(j));
    (*cloud)[j] = pcl::PointXYZ(static_cast<float>(q.x()), static_cast<float>(q.y()),
                                static_cast<float>(q.z()));
  }
  pcl::PointCloud<pcl::PointXYZ>::Ptr foreground(new pcl::PointCloud<pcl::PointXYZ>);
  foreground->push_back(pcl::PointXYZ(0, 0, 0));
  std::vector<pcl::PointIndices> clusters;
  try {
    pcl::MinCutSegmentation<pcl::PointXYZ> cut;
    cut.setInputCloud(cloud);
    cut.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
    cut.setForegroundPoints(foreground);
    cut.setSigma(result.sigma);
    cut.setRadius(options.radius);
    cut.setNumberOfNeighbours(options.k);
    cut.setSourceWeight(options.source_weight);
    cut.extract(clusters);
    result.max_flow = cut.getMaxFlow();
  } catch (const std::exception& e) {
    return Internal(std::string("min-cut segmentation failed in PCL: ") + e.what());
  }
  if (clusters.size() != 2) {
    return Internal("min-cut segmentation: PCL returned " + std::to_string(clusters.size()) +
                    " clusters, expected background and foreground");
  }
  for (int j : clusters[1].indices) result.foreground.push_back(idx[static_cast<size_t>(j)]);
  std::sort(result.foreground.begin(), result.foreground.end());
  return result;
}

}  // namespace percept::cloud
