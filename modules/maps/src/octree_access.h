// Private to percept_maps: the OcTree inside an OccupancyMap, for the
// module's own sources that need OctoMap itself (the scan simulator's ray
// casting). The public header names no OctoMap type; OccupancyMap declares
// OccupancyMapAccess a friend.
#pragma once

#include <octomap/OcTree.h>

#include "percept/maps/occupancy_map.h"

namespace percept::maps {

struct OccupancyMapAccess {
  // Defined in occupancy_map.cc. The tree is the map's own (heap-allocated):
  // the reference stays valid when the map is moved from, and ends when the
  // map that holds the tree is destroyed or assigned to.
  static const octomap::OcTree& Octree(const OccupancyMap& map);
};

inline const octomap::OcTree& Octree(const OccupancyMap& map) {
  return OccupancyMapAccess::Octree(map);
}

}  // namespace percept::maps
