// Synthetic recognition scenes with exact ground truth: models placed at
// random poses on a table, seen by a simulated range sensor, with occluders
// and noise. For recall/precision curves of the recognizers.
//
// The sensor sits at the origin and looks along +z (y down, as a camera); it
// samples a grid of rays with an angular step that gives `spacing` (as a
// fraction of the largest model diameter D) at the objects' distance, and
// keeps the nearest surface per ray (a z-buffer of the densely sampled model
// surfaces, each sample splatted onto its ray). The table is the plane y =
// table_y below the objects, seen where no object is nearer.
//
// Each object: a uniformly random rotation, then moved so that its lowest
// point touches the table, at a random free spot of a grid of cells 1.3 D
// wide (no two objects intersect). Occlusion: of the rays that see an
// object, the fraction `occlusion` on one side of a random image direction
// is given to an occluder (a flat panel 0.25 D in front of the object), so
// the object is occluded by that fraction of its visible area. Noise:
// Gaussian along each ray, sigma = noise * D.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::recognition3d {

struct SyntheticSceneOptions {
  int min_objects = 1;
  int max_objects = 5;
  double occlusion = 0.3;  // in [0, 0.9]
  double noise = 0.005;    // fraction of D
  double spacing = 0.01;   // ray spacing at the objects, fraction of D
  double distance = 4.0;   // sensor to the table centre, in D
  uint64_t seed = 0;
  Status Check() const;
};

struct SyntheticObject {
  int model = 0;                                        // index into the models
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();   // p_scene = pose * p_model
  size_t visible_points = 0;  // scene points of this object (after occlusion)
  double occlusion = 0;       // fraction of its unoccluded view given to the occluder
};

struct SyntheticScene {
  PointSet cloud;       // no normals; labels: 0 table, -1 occluders, k + 1 object k
  std::vector<SyntheticObject> objects;
  Eigen::Vector3d viewpoint = Eigen::Vector3d::Zero();
};

// `models`: dense surface samples of each model (e.g. SampleMesh with a few
// hundred thousand points) in model coordinates; `diameters` their
// diameters.
StatusOr<SyntheticScene> MakeSyntheticScene(const std::vector<PointSet>& models,
                                            const std::vector<double>& diameters,
                                            const SyntheticSceneOptions& options);

}  // namespace percept::recognition3d
