// Local 3D descriptors at keypoints, and their matching.
//
//   shot  SHOT (Tombari, Salti & Di Stefano 2010): 352 bins, histograms of
//         normal angles in 32 spatial sectors of a disambiguated local
//         reference frame; also returns that frame per keypoint.
//   fpfh  fast point feature histograms (Rusu 2009): 33 bins.
//   spin  spin images (Johnson & Hebert 1999): for each neighbour, alpha =
//         its distance from the keypoint's normal line and beta = its
//         signed height along the normal, binned on a (width + 1) x
//         (2 width + 1) grid; 153 bins for width 8.
//   pfh   point feature histograms (Rusu 2008): the angle triplets of every
//         pair of neighbours, 5 x 5 x 5 = 125 bins (quadratic in the
//         neighbours: slow at large radii).
//   3dsc  3D shape context with a unique local reference frame (Tombari,
//         Salti & Di Stefano 2010, PCL's UniqueShapeContext): point counts in
//         14 azimuth x 14 elevation x 10 log-radius bins, 1960.
//
// SHOT and spin images are ours (src/shot.cc: the descriptor of PCL's
// SHOTEstimation within 1e-6, about 4x faster; `pcl_shot` runs PCL's
// instead); FPFH, PFH and 3dsc run on PCL (src/pcl_descriptors*.cc), all
// behind this interface: each keypoint looks at the `surface` points within `radius`,
// whose normals must be given. A keypoint whose neighbourhood is too small
// (fewer than `min_neighbors` points, or a histogram that is not finite)
// is marked invalid; matching skips it.
//
// Matching: for each scene descriptor, its nearest model descriptor (exact
// by default: brute force by blocked matrix products, which in these
// dimensions beats a k-d tree; FLANN's randomized trees otherwise), kept when the distance is at most
// max_distance and, with ratio < 1, when it is below ratio times the second
// nearest (Lowe's test).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::recognition3d {

enum class DescriptorType { kShot, kFpfh, kSpin, kPfh, kShapeContext };

// "shot", "fpfh", "spin", "pfh", "3dsc". InvalidArgument naming the accepted names otherwise.
StatusOr<DescriptorType> DescriptorTypeFromName(const std::string& name);
const char* DescriptorTypeName(DescriptorType type);

struct DescriptorOptions {
  DescriptorType type = DescriptorType::kShot;
  double radius = 0.02;  // support radius (metres, > 0)
  int spin_width = 8;    // spin: image width in bins (>= 2)
  int min_neighbors = 5; // fewer points within radius: invalid
  int threads = 0;       // 0 = all cores
  // SHOT by PCL's SHOTEstimationOMP instead of ours (the same descriptor
  // within float rounding; for comparison).
  bool pcl_shot = false;
  Status Check() const;
};

// Bins per descriptor: 352, 33, (w + 1)(2w + 1) for spin images, 125, 1960.
int DescriptorSize(const DescriptorOptions& options);

struct Descriptors {
  DescriptorType type = DescriptorType::kShot;
  Eigen::MatrixXf values;         // DescriptorSize rows, one column per keypoint
  std::vector<char> valid;        // per keypoint
  // SHOT only: the local reference frame of each keypoint, its x, y, z axes
  // as the three columns of a rotation (world from local), stored column by
  // column (9 rows). Empty for the other types.
  Eigen::Matrix<float, 9, Eigen::Dynamic> frames;
  size_t size() const { return valid.size(); }
  size_t NumValid() const;
};

// Descriptors at surface.positions.col(k) for each k in `keypoints`.
// InvalidArgument when the surface has no normals or an index is out of
// range.
StatusOr<Descriptors> ComputeDescriptors(const PointSet& surface, const std::vector<int>& keypoints,
                                         const DescriptorOptions& options);

struct MatchOptions {
  double max_distance = 0;  // descriptor-space L2; 0: no limit
  double ratio = 1.0;       // in (0, 1]; 1: no ratio test
  // Exact search (the answer of PCL's KdTreeFLANN, by brute force); false:
  // FLANN's 4 randomized trees with `checks` leaves visited, seeded.
  bool exact = true;
  int checks = 256;
  int threads = 0;
  Status Check() const;
};

struct DescriptorMatch {
  int model = 0;  // index into the model's keypoints
  int scene = 0;  // index into the scene's keypoints
  float distance = 0;
};

// Ordered by scene index. The two sets must be of one type and size.
StatusOr<std::vector<DescriptorMatch>> MatchDescriptors(const Descriptors& model,
                                                        const Descriptors& scene,
                                                        const MatchOptions& options);

}  // namespace percept::recognition3d
