// Writes a PointSet as PLY (binary little endian or ASCII): double x y z,
// then normals (float nx ny nz), colours (uchar red green blue), intensity
// (float) and label (int) when present, then any extra float properties.
// Positions are written in world coordinates (the origin added back).
#pragma once

#include <string>
#include <vector>

#include "percept/core/point_set.h"

namespace percept {

// A float property per vertex, written after the PointSet's own (values
// has one entry per point).
struct PlyScalarField {
  std::string name;
  Eigen::VectorXf values;
};

std::string PointSetToPly(const PointSet& points, bool binary,
                          const std::vector<std::string>& comments = {},
                          const std::vector<PlyScalarField>& extra = {});

}  // namespace percept
