// Private to percept_maps: the OcTree inside an OccupancyMap, for the
// module's own sources that need OctoMap itself (the scan simulator's ray
// casting), and our poses as OctoMap's. The public header names no OctoMap type; OccupancyMap declares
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

// `pose` in OctoMap's single precision (as its .graph files and graph2tree
// hold poses).
inline octomath::Pose6D ToOctomapPose(const Rigid3& pose) {
  const Eigen::Quaterniond& q = pose.rotation;
  return octomath::Pose6D(
      octomath::Vector3(static_cast<float>(pose.translation.x()),
                        static_cast<float>(pose.translation.y()),
                        static_cast<float>(pose.translation.z())),
      octomath::Quaternion(static_cast<float>(q.w()), static_cast<float>(q.x()),
                           static_cast<float>(q.y()), static_cast<float>(q.z())));
}

}  // namespace percept::maps
