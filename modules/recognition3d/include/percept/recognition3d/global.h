// The global (segmentation-first) side of recognition: partial views of a
// model rendered from a tessellated sphere of viewpoints, and one global
// descriptor per view or per scene cluster.
//
//   vfh  viewpoint feature histogram (Rusu et al. 2010): 308 bins, the
//        FPFH-style angles of every point's normal against the cluster's
//        centroid and mean normal, plus the angle to the viewing direction.
//        Invariant to a roll about the viewing direction, not to the view.
//        Through PCL's VFHEstimation (src/pcl_global_descriptors.cc).
//   esf  ensemble of shape functions (Wohlkinger & Vincze 2011): 640 bins
//        of distances, angles and areas of random point triples, classed by
//        whether their lines run on, off or across the surface (a 64^3 voxel
//        grid of the cloud). No normals; rotation and scale invariant. Ours
//        (src/esf.cc): PCL's ESFEstimation seeds the C library's global
//        rand() from the clock, so its results change from run to run and
//        race between threads; ours is seeded.
//   cvfh clustered viewpoint feature histogram (Aldoma et al. 2011): the
//        cloud cut into smooth regions (region growing over normals within
//        0.125 rad, points of curvature above 0.03 left out, regions of at
//        least 50 points), and one 308-bin VFH per region, taken about that
//        region's centroid and mean normal and with the size component:
//        several descriptors per cloud, so that a region the scene still
//        shows is described as in the full view whatever occludes the rest.
//        Through PCL's CVFHEstimation (bins normalised), lengths of 3 `voxel`
//        (its region growing and normals); the curvature is our surface
//        variation over that radius.
//
// Views: a camera on each vertex of an icosahedron subdivided
// `subdivisions` times (12, 42, 162 ... viewpoints) at `distance` model
// diameters from the centroid, looking at it. A z-buffer of the model's
// surface points (pixels of `pixel` model diameters at the centroid's depth)
// keeps, per pixel, the nearest point when it faces the camera: one point
// per pixel, as a range sensor there would sample the model.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::recognition3d {

enum class GlobalDescriptorType { kVfh, kEsf, kCvfh };

// "vfh", "esf", "cvfh". InvalidArgument naming the accepted names otherwise.
StatusOr<GlobalDescriptorType> GlobalDescriptorTypeFromName(const std::string& name);
const char* GlobalDescriptorTypeName(GlobalDescriptorType type);
int GlobalDescriptorSize(GlobalDescriptorType type);  // 308, 640, 308

// One descriptor of the whole `cloud` (VFH needs its normals and the
// viewpoint, in the cloud's local coordinates; ESF uses neither).
// FailedPrecondition for fewer than 10 points or a histogram that is not
// finite; InvalidArgument for CVFH, which gives several.
StatusOr<Eigen::VectorXf> ComputeGlobalDescriptor(const PointSet& cloud, GlobalDescriptorType type,
                                                  const Eigen::Vector3d& viewpoint);

// A cloud's descriptors, one per column, each with the point and normal it
// is taken about: the cloud's centroid and mean normal (ESF: a zero normal),
// or for CVFH its region's (cloud coordinates).
struct GlobalDescriptors {
  Eigen::MatrixXf values;
  Eigen::Matrix3Xf centroids;
  Eigen::Matrix3Xf normals;
};

// One descriptor for VFH and ESF, one per smooth region for CVFH (whose
// lengths follow `voxel`, the cloud's sampling, > 0). FailedPrecondition as
// above, or when no region gives a finite histogram.
StatusOr<GlobalDescriptors> ComputeGlobalDescriptors(const PointSet& cloud, GlobalDescriptorType type,
                                                     const Eigen::Vector3d& viewpoint, double voxel);

struct ViewOptions {
  int subdivisions = 1;          // 0: 12 views, 1: 42, 2: 162
  double distance = 3.0;         // camera to centroid, in model diameters (> 0.6)
  double pixel = 0.015;          // pixel size at the centroid, in diameters
  Status Check() const;
};

struct ModelView {
  // p_camera = cam_from_model * [p_model; 1]: the camera looks along +z, y
  // down, the model's centroid on the optical axis.
  Eigen::Matrix4d cam_from_model = Eigen::Matrix4d::Identity();
  Eigen::Vector3d camera = Eigen::Vector3d::Zero();  // its centre, model coordinates
  std::vector<int> visible;  // indices into the rendered surface
};

// Views of `surface` (model coordinates, with normals facing outward)
// around `centroid`, for a model of `diameter`.
StatusOr<std::vector<ModelView>> RenderViews(const PointSet& surface, const Eigen::Vector3d& centroid,
                                             double diameter, const ViewOptions& options);

// The points of a view (a subset of `surface`, with its normals).
PointSet ViewCloud(const PointSet& surface, const ModelView& view);

}  // namespace percept::recognition3d
