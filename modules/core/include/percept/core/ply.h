// Writes a PointSet as PLY (binary little endian or ASCII): double x y z,
// then normals (float nx ny nz), colours (uchar red green blue), intensity
// (float) and label (int) when present. Positions are written in world
// coordinates (the origin added back).
#pragma once

#include <string>
#include <vector>

#include "percept/core/point_set.h"

namespace percept {

std::string PointSetToPly(const PointSet& points, bool binary,
                          const std::vector<std::string>& comments = {});

}  // namespace percept
