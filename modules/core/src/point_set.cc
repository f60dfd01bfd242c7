#include "percept/core/point_set.h"

namespace percept {

void PointSet::Resize(size_t n) {
  const auto cols = static_cast<Eigen::Index>(n);
  positions.conservativeResize(3, cols);
  if (HasNormals()) normals.conservativeResize(3, cols);
  if (HasColors()) colors.conservativeResize(3, cols);
  if (HasIntensities()) intensities.conservativeResize(cols);
  if (HasLabels()) labels.conservativeResize(cols);
}

void PointSet::ShiftOrigin(const Eigen::Vector3d& new_origin) {
  positions.colwise() += origin - new_origin;
  origin = new_origin;
}

PointSet PointSet::Select(const std::vector<bool>& mask) const {
  PointSet out;
  out.origin = origin;
  // Entries of the mask past the last point are ignored.
  Eigen::Index n = 0;
  for (size_t i = 0; i < mask.size() && i < size(); ++i) n += mask[i] ? 1 : 0;
  out.positions.resize(3, n);
  if (HasNormals()) out.normals.resize(3, n);
  if (HasColors()) out.colors.resize(3, n);
  if (HasIntensities()) out.intensities.resize(n);
  if (HasLabels()) out.labels.resize(n);
  Eigen::Index j = 0;
  for (Eigen::Index i = 0; i < positions.cols() && i < static_cast<Eigen::Index>(mask.size()); ++i) {
    if (!mask[static_cast<size_t>(i)]) continue;
    out.positions.col(j) = positions.col(i);
    if (HasNormals()) out.normals.col(j) = normals.col(i);
    if (HasColors()) out.colors.col(j) = colors.col(i);
    if (HasIntensities()) out.intensities(j) = intensities(i);
    if (HasLabels()) out.labels(j) = labels(i);
    ++j;
  }
  return out;
}

Status PointSet::Check() const {
  const Eigen::Index n = positions.cols();
  auto bad = [&](const char* what, Eigen::Index got) {
    return FailedPrecondition(std::string("point set: ") + what + " has " + std::to_string(got) +
                              " entries for " + std::to_string(n) + " points");
  };
  if (HasNormals() && normals.cols() != n) return bad("normals", normals.cols());
  if (HasColors() && colors.cols() != n) return bad("colors", colors.cols());
  if (HasIntensities() && intensities.size() != n) return bad("intensities", intensities.size());
  if (HasLabels() && labels.size() != n) return bad("labels", labels.size());
  return Status::Ok();
}

}  // namespace percept
