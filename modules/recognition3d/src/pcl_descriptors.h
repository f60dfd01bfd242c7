// Private: the descriptors that run on PCL (pcl_descriptors.cc: SHOT and
// FPFH; pcl_descriptors_more.cc: PFH and the unique shape context; each
// unit that includes PCL's feature headers costs about 20 s and 1 GB to
// compile).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "percept/core/status.h"
#include "percept/recognition3d/descriptors.h"

namespace percept::recognition3d::internal {

// A histogram is usable when finite and not all zero.
bool Usable(const float* h, int n);

// SHOT (with its frames) or FPFH at `keypoints` (columns of `surface`), both
// given relative to one local frame in float. `normals` belong to the
// surface. Fills out->values, out->valid (finite, non-zero histogram) and,
// for SHOT, out->frames.
Status ComputePclDescriptors(const Eigen::Matrix3Xf& surface, const Eigen::Matrix3Xf& normals,
                             const std::vector<int>& keypoints, const DescriptorOptions& options,
                             Descriptors* out);

// PFH or the 3D shape context (options.type kPfh, kShapeContext), as above.
Status ComputeMorePclDescriptors(const Eigen::Matrix3Xf& surface, const Eigen::Matrix3Xf& normals,
                                 const std::vector<int>& keypoints,
                                 const DescriptorOptions& options, Descriptors* out);

}  // namespace percept::recognition3d::internal
