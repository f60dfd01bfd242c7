// Private: our SHOT (Tombari, Salti & Di Stefano 2010), the descriptor PCL's
// SHOTEstimation computes (the authors' code; the same frames, and bins
// within 1e-6), with one radius search per keypoint for both the local
// reference frame and the histogram (PCL searches twice and allocates per
// keypoint) and polynomial arc functions. Used for DescriptorType::kShot
// unless DescriptorOptions::pcl_shot asks for PCL's.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "percept/cloud/kdtree.h"
#include "percept/core/status.h"
#include "percept/recognition3d/descriptors.h"

namespace percept::recognition3d::internal {

// SHOT at surface.col(keypoints[k]) for every k with out->valid[k] set on
// entry (others are zeroed and stay invalid). `tree` indexes `surface`;
// `normals` belong to it (non-finite ones are skipped as PCL skips them).
// Fills out->values and out->frames; clears out->valid[k] where the
// neighbourhood is too small (fewer than options.min_neighbors points, or
// fewer than 5 distinct from the keypoint, as PCL requires) or the frame or
// histogram is not finite.
Status ComputeShot(const Eigen::Matrix3Xd& surface, const Eigen::Matrix3Xf& normals,
                   const cloud::KdTree& tree, const std::vector<int>& keypoints,
                   const DescriptorOptions& options, Descriptors* out);

}  // namespace percept::recognition3d::internal
