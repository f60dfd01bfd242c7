// Names, option checks, transform errors and transform files of
// registration.h (the algorithms are in icp.cc and pcl_registration.cc).
#include "percept/cloud/registration.h"

#include <Eigen/Core>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "percept/core/atomic_file.h"
#include "percept/core/strings.h"

namespace percept::cloud {
namespace {

template <typename E>
StatusOr<E> FromName(const std::string& what, const std::string& name,
                     const std::vector<std::string>& names, const std::vector<E>& values) {
  const std::string lower = ToLower(name);
  for (size_t i = 0; i < names.size(); ++i) {
    if (lower == names[i]) return values[i];
  }
  std::string message = "unknown " + what + " '" + name + "'; expected one of " + Join(names, ", ");
  const std::string close = ClosestMatch(lower, names);
  if (!close.empty()) message += " (did you mean " + close + "?)";
  return InvalidArgument(message);
}

}  // namespace

StatusOr<IcpMethod> IcpMethodFromName(const std::string& name) {
  return FromName<IcpMethod>(
      "ICP method", name, {"point_to_point", "point_to_plane", "gicp"},
      {IcpMethod::kPointToPoint, IcpMethod::kPointToPlane, IcpMethod::kGicp});
}

const char* IcpMethodName(IcpMethod method) {
  switch (method) {
    case IcpMethod::kPointToPoint:
      return "point_to_point";
    case IcpMethod::kPointToPlane:
      return "point_to_plane";
    case IcpMethod::kGicp:
      return "gicp";
  }
  return "unknown";
}

StatusOr<RobustKernel> RobustKernelFromName(const std::string& name) {
  return FromName<RobustKernel>("robust kernel", name, {"none", "huber", "tukey"},
                                {RobustKernel::kNone, RobustKernel::kHuber, RobustKernel::kTukey});
}

const char* RobustKernelName(RobustKernel kernel) {
  switch (kernel) {
    case RobustKernel::kNone:
      return "none";
    case RobustKernel::kHuber:
      return "huber";
    case RobustKernel::kTukey:
      return "tukey";
  }
  return "unknown";
}

Status IcpOptions::Check() const {
  if (!(max_correspondence_distance > 0) || !std::isfinite(max_correspondence_distance)) {
    return InvalidArgument(
        "IcpOptions.max_correspondence_distance must be a finite value > 0 (metres), got " +
        FormatNumber(max_correspondence_distance));
  }
  if (max_iterations < 1) {
    return InvalidArgument("IcpOptions.max_iterations must be >= 1, got " +
                           std::to_string(max_iterations));
  }
  if (!(relative_fitness >= 0) || !(relative_rmse >= 0)) {
    return InvalidArgument("IcpOptions.relative_fitness and relative_rmse must be >= 0, got " +
                           FormatNumber(relative_fitness) + " and " + FormatNumber(relative_rmse));
  }
  if (!(kernel_scale >= 0) || !std::isfinite(kernel_scale)) {
    return InvalidArgument(
        "IcpOptions.kernel_scale must be a finite value >= 0 (0: max_correspondence_distance / 3), "
        "got " +
        FormatNumber(kernel_scale));
  }
  for (size_t i = 0; i < voxel_levels.size(); ++i) {
    const double v = voxel_levels[i];
    if (!(v >= 0) || !std::isfinite(v)) {
      return InvalidArgument("IcpOptions.voxel_levels[" + std::to_string(i) +
                             "] must be a finite value >= 0 (metres; 0 = full resolution), got " +
                             FormatNumber(v));
    }
    if (i > 0 && !(v < voxel_levels[i - 1])) {
      return InvalidArgument(
          "IcpOptions.voxel_levels must be strictly decreasing (coarse to fine), "
          "but entry " +
          std::to_string(i) + " (" + FormatNumber(v) + ") follows " + FormatNumber(voxel_levels[i - 1]));
    }
  }
  if (normal_neighbors < 3) {
    return InvalidArgument("IcpOptions.normal_neighbors must be >= 3, got " +
                           std::to_string(normal_neighbors));
  }
  if (!(min_fitness >= 0 && min_fitness <= 1)) {
    return InvalidArgument("IcpOptions.min_fitness must be in [0, 1], got " + FormatNumber(min_fitness));
  }
  if (threads < 0) {
    return InvalidArgument("IcpOptions.threads must be >= 0 (0: all cores), got " +
                           std::to_string(threads));
  }
  return Status::Ok();
}

double RotationErrorDeg(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  const Eigen::Matrix3d r = a.topLeftCorner<3, 3>() * b.topLeftCorner<3, 3>().transpose();
  // atan2 of sin and cos of the angle: accurate for small angles too, unlike
  // acos((trace - 1) / 2).
  const double sin2 =
      Eigen::Vector3d(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1)).norm();
  const double cos2 = r.trace() - 1;
  return std::atan2(sin2, cos2) * 180.0 / M_PI;
}

double TranslationError(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  // Translation of a * b^-1 = t_a - R_a R_b^T t_b.
  const Eigen::Matrix3d rb_t = b.topLeftCorner<3, 3>().transpose();
  const Eigen::Vector3d t =
      a.topRightCorner<3, 1>() - a.topLeftCorner<3, 3>() * (rb_t * b.topRightCorner<3, 1>());
  return t.norm();
}

StatusOr<Eigen::Matrix4d> ReadTransform(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(const std::string text, ReadFile(path));
  Eigen::Matrix4d m;
  int rows = 0;
  int line_no = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t eol = text.find('\n', pos);
    if (eol == std::string::npos) eol = text.size();
    ++line_no;
    std::string line = text.substr(pos, eol - pos);
    pos = eol + 1;
    const size_t hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::vector<std::pair<double, size_t>> values;  // value, column (1-based)
    size_t i = 0;
    while (i < line.size()) {
      const char ch = line[i];
      if (ch == ' ' || ch == '\t' || ch == '\r' || ch == ',') {
        ++i;
        continue;
      }
      size_t j = i;
      while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r' &&
             line[j] != ',') {
        ++j;
      }
      const std::string token = line.substr(i, j - i);
      double v = 0;
      const char* first = token.data();
      if (*first == '+') ++first;
      const auto [end, ec] = std::from_chars(first, token.data() + token.size(), v);
      const std::string where = path + ":" + std::to_string(line_no) + ":" + std::to_string(i + 1);
      if (ec != std::errc() || end != token.data() + token.size()) {
        return ParseError(where + ": expected a number, found '" + token + "'");
      }
      if (!std::isfinite(v))
        return ParseError(where + ": expected a finite number, found '" + token + "'");
      values.emplace_back(v, i + 1);
      i = j;
    }
    if (values.empty()) {
      if (eol == text.size()) break;
      continue;
    }
    if (rows == 4) {
      return ParseError(path + ":" + std::to_string(line_no) + ":" +
                        std::to_string(values[0].second) +
                        ": expected the end of the 4x4 matrix, found a fifth row");
    }
    if (values.size() != 4) {
      const size_t col = values.size() > 4 ? values[4].second : line.size() + 1;
      return ParseError(path + ":" + std::to_string(line_no) + ":" + std::to_string(col) +
                        ": expected 4 numbers in row " + std::to_string(rows + 1) +
                        " of the 4x4 matrix, found " + std::to_string(values.size()));
    }
    for (int c = 0; c < 4; ++c) m(rows, c) = values[static_cast<size_t>(c)].first;
    ++rows;
    if (rows == 4) {
      const Eigen::RowVector4d last = m.row(3);
      if ((last - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
        return ParseError(path + ":" + std::to_string(line_no) +
                          ":1: expected the last row of a rigid transform to be 0 0 0 1");
      }
    }
    if (eol == text.size()) break;
  }
  if (rows < 4) {
    return ParseError(path + ":" + std::to_string(line_no) +
                      ": expected 4 rows of 4 numbers (a 4x4 row-major matrix), found " +
                      std::to_string(rows) + " row" + (rows == 1 ? "" : "s"));
  }
  return m;
}

Status WriteTransform(const std::string& path, const Eigen::Matrix4d& t,
                      const std::string& comment) {
  if (!t.allFinite()) return InvalidArgument(path + ": the transform to write is not finite");
  std::string out;
  if (!comment.empty()) {
    std::istringstream lines(comment);
    std::string line;
    while (std::getline(lines, line)) out += "# " + line + "\n";
  }
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      if (c > 0) out += ' ';
      out += FormatDouble17(t(r, c));
    }
    out += '\n';
  }
  return WriteFileAtomic(path, out);
}

}  // namespace percept::cloud
