// PointSet: a point cloud as struct-of-arrays of Eigen matrices. Positions are
// stored relative to `origin` (large georeferenced coordinates are shifted on
// load and shifted back on save, so float precision is not lost).
#pragma once

#include <cstdint>

#include <Eigen/Core>

#include "percept/core/status.h"

namespace percept {

struct PointSet {
  Eigen::Matrix3Xd positions;                      // relative to origin
  Eigen::Matrix3Xf normals;                        // empty or same size
  Eigen::Matrix<uint8_t, 3, Eigen::Dynamic> colors;  // empty or same size
  Eigen::VectorXf intensities;                     // empty or same size
  Eigen::VectorXi labels;                          // empty or same size
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();

  size_t size() const { return static_cast<size_t>(positions.cols()); }
  bool empty() const { return positions.cols() == 0; }
  bool HasNormals() const { return normals.cols() != 0; }
  bool HasColors() const { return colors.cols() != 0; }
  bool HasIntensities() const { return intensities.size() != 0; }
  bool HasLabels() const { return labels.size() != 0; }

  // Resizes positions and every attribute that is present.
  void Resize(size_t n);
  // Position in world coordinates (origin added back).
  Eigen::Vector3d World(size_t i) const { return positions.col(static_cast<Eigen::Index>(i)) + origin; }
  // Moves the origin to `new_origin`, keeping world coordinates unchanged.
  void ShiftOrigin(const Eigen::Vector3d& new_origin);
  // Keeps the points whose mask entry is true, in order.
  PointSet Select(const std::vector<bool>& mask) const;
  // Every present attribute has one entry per point.
  Status Check() const;
};

}  // namespace percept
