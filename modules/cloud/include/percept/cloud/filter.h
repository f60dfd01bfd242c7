// Cloud filters. Each returns a new PointSet with every present attribute
// carried along; none changes the origin.
#pragma once

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {

// Drops points with a NaN or infinite coordinate (or normal, when present).
PointSet RemoveNonFinite(const PointSet& points);

// One point per occupied voxel of edge `voxel` (metres, > 0): the centroid of
// its points, with averaged (renormalised) normals, averaged colours and
// intensities, and the most frequent label. Voxels are anchored at the
// origin, so two clouds with the same origin share a grid. InvalidArgument for
// a non-positive or non-finite voxel.
StatusOr<PointSet> VoxelDownsample(const PointSet& points, double voxel);

// PCL's StatisticalOutlierRemoval: the mean distance of each point to its k
// neighbours; points whose mean exceeds mean + std_ratio * stddev (over the
// cloud) are removed.
StatusOr<PointSet> StatisticalOutlierRemoval(const PointSet& points, int k, double std_ratio,
                                             int threads = 0);

// Removes points with fewer than `min_neighbors` other points within `radius`.
StatusOr<PointSet> RadiusOutlierRemoval(const PointSet& points, double radius, int min_neighbors,
                                        int threads = 0);

// Keeps the points inside the axis-aligned box [min, max] (world
// coordinates, inclusive); `invert` keeps the outside.
StatusOr<PointSet> CropBox(const PointSet& points, const Eigen::Vector3d& min,
                           const Eigen::Vector3d& max, bool invert = false);

}  // namespace percept::cloud
