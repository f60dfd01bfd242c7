#include "percept/maps/scans.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include <octomap/ScanGraph.h>

#include "octree_access.h"
#include "percept/core/atomic_file.h"
#include "percept/core/strings.h"

namespace percept::maps {
namespace {

namespace fs = std::filesystem;

std::string Where(const std::string& path, int line, size_t col) {
  return path + ":" + std::to_string(line) + ":" + std::to_string(col);
}

std::string Stem(const std::string& name) { return fs::path(name).stem().string(); }

bool IsCloudFile(const fs::path& p) {
  const std::string ext = ToLower(p.extension().string());
  return ext == ".ply" || ext == ".pcd" || ext == ".xyz" || ext == ".txt" || ext == ".pts" ||
         ext == ".csv";
}

// Walks the .graph layout (README of the mapping data) without allocating, so
// that a damaged file is refused with a byte offset before OctoMap reads it
// (OctoMap's reader trusts the counts it finds).
Status CheckGraphLayout(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(const std::string data, ReadFile(path));
  const uint64_t size = data.size();
  uint64_t offset = 0;
  auto read_u32 = [&](uint32_t* v, const char* what) -> Status {
    if (offset + 4 > size) {
      return ParseError(path + ": byte " + std::to_string(offset) + ": file ends where " + what +
                        " was expected (a truncated .graph?)");
    }
    std::memcpy(v, data.data() + offset, 4);
    offset += 4;
    return Status::Ok();
  };
  auto skip = [&](uint64_t bytes, const char* what) -> Status {
    if (offset + bytes > size) {
      return ParseError(path + ": byte " + std::to_string(offset) + ": file ends inside " + what +
                        " (" + std::to_string(bytes) + " bytes expected, " +
                        std::to_string(size - offset) + " left)");
    }
    offset += bytes;
    return Status::Ok();
  };
  auto vector_block = [&](uint32_t expected_count, const char* what) -> Status {
    uint32_t count = 0;
    const uint64_t at = offset;
    PERCEPT_RETURN_IF_ERROR(read_u32(&count, what));
    if (count != expected_count) {
      return ParseError(path + ": byte " + std::to_string(at) + ": expected the " + what +
                        " block size " + std::to_string(expected_count) + ", found " +
                        std::to_string(count) + " (not an OctoMap .graph file?)");
    }
    return skip(8ull * count, what);
  };
  uint32_t nodes = 0;
  PERCEPT_RETURN_IF_ERROR(read_u32(&nodes, "the node count"));
  for (uint32_t n = 0; n < nodes; ++n) {
    uint32_t points = 0;
    PERCEPT_RETURN_IF_ERROR(read_u32(&points, "a point count"));
    if (28ull * points > size - offset) {
      return ParseError(path + ": byte " + std::to_string(offset - 4) + ": node " +
                        std::to_string(n) + " declares " + std::to_string(points) +
                        " points, more than the file can hold");
    }
    for (uint32_t i = 0; i < points; ++i) {
      PERCEPT_RETURN_IF_ERROR(vector_block(3, "point"));
    }
    PERCEPT_RETURN_IF_ERROR(vector_block(3, "pose translation"));
    PERCEPT_RETURN_IF_ERROR(vector_block(4, "pose quaternion"));
    uint32_t id = 0;
    PERCEPT_RETURN_IF_ERROR(read_u32(&id, "a node id"));
  }
  uint32_t edges = 0;
  PERCEPT_RETURN_IF_ERROR(read_u32(&edges, "the edge count"));
  for (uint32_t e = 0; e < edges; ++e) {
    PERCEPT_RETURN_IF_ERROR(skip(8, "an edge's node ids"));
    PERCEPT_RETURN_IF_ERROR(vector_block(3, "edge translation"));
    PERCEPT_RETURN_IF_ERROR(vector_block(4, "edge quaternion"));
    PERCEPT_RETURN_IF_ERROR(skip(8, "an edge weight"));
  }
  if (offset != size) {
    return ParseError(path + ": byte " + std::to_string(offset) + ": " +
                      std::to_string(size - offset) +
                      " bytes left after the last edge (not an OctoMap .graph file?)");
  }
  return Status::Ok();
}


}  // namespace

StatusOr<std::vector<PoseEntry>> ReadPoseFile(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  std::vector<PoseEntry> poses;
  std::set<std::string> names;
  std::istringstream lines(text);
  std::string line;
  int line_no = 0;
  while (std::getline(lines, line)) {
    ++line_no;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    // Tokens with their columns.
    std::vector<std::pair<std::string, size_t>> tokens;
    size_t pos = first;
    while (pos < line.size()) {
      const size_t end = line.find_first_of(" \t\r", pos);
      const size_t stop = end == std::string::npos ? line.size() : end;
      if (stop > pos) tokens.emplace_back(line.substr(pos, stop - pos), pos + 1);
      if (end == std::string::npos) break;
      pos = line.find_first_not_of(" \t\r", end);
      if (pos == std::string::npos) break;
    }
    if (tokens.size() != 8) {
      return ParseError(Where(path, line_no, first + 1) + ": expected 8 fields `name tx ty tz qx "
                        "qy qz qw`, found " + std::to_string(tokens.size()));
    }
    double v[7];
    for (int k = 0; k < 7; ++k) {
      const std::string& tok = tokens[k + 1].first;
      char* end = nullptr;
      v[k] = std::strtod(tok.c_str(), &end);
      if (end == tok.c_str() || *end != '\0') {
        return ParseError(Where(path, line_no, tokens[k + 1].second) +
                          ": expected a number, found '" + tok + "'");
      }
      if (!std::isfinite(v[k])) {
        return ParseError(Where(path, line_no, tokens[k + 1].second) +
                          ": expected a finite number, found '" + tok + "'");
      }
    }
    Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    const double norm = q.norm();
    if (std::abs(norm - 1.0) > 1e-3) {
      return ParseError(Where(path, line_no, tokens[4].second) +
                        ": the quaternion (qx qy qz qw) has norm " + std::to_string(norm) +
                        ", expected a unit quaternion");
    }
    q.normalize();
    PoseEntry entry;
    entry.name = tokens[0].first;
    entry.world_from_sensor = Rigid3(q, Eigen::Vector3d(v[0], v[1], v[2]));
    if (!names.insert(Stem(entry.name)).second) {
      return ParseError(Where(path, line_no, first + 1) + ": scan '" + entry.name +
                        "' has a second pose line");
    }
    poses.push_back(std::move(entry));
  }
  if (poses.empty()) return ParseError(path + ": no pose lines (expected `name tx ty tz qx qy qz qw`)");
  return poses;
}

Status WritePoseFile(const std::string& path, const std::vector<PoseEntry>& poses,
                     const std::string& comment) {
  std::string out;
  std::istringstream comments(comment);
  std::string line;
  while (std::getline(comments, line)) out += "# " + line + "\n";
  out += "# name tx ty tz qx qy qz qw (sensor -> world)\n";
  for (const PoseEntry& p : poses) {
    const Eigen::Vector3d& t = p.world_from_sensor.translation;
    const Eigen::Quaterniond& q = p.world_from_sensor.rotation;
    out += p.name;
    for (double v : {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()}) {
      out += ' ';
      out += FormatDouble17(v);
    }
    out += '\n';
  }
  return WriteFileAtomic(path, out);
}

std::vector<PoseEntry> PosesOf(const std::vector<Scan>& scans) {
  std::vector<PoseEntry> poses;
  poses.reserve(scans.size());
  for (const Scan& s : scans) poses.push_back({s.name, s.world_from_sensor});
  return poses;
}

StatusOr<std::vector<Rigid3>> PosesForScans(const std::vector<PoseEntry>& poses,
                                            const std::vector<Scan>& scans,
                                            const std::string& pose_file,
                                            bool extra_poses_allowed) {
  std::map<std::string, size_t> index;
  for (size_t k = 0; k < scans.size(); ++k) index.emplace(scans[k].name, k);
  std::vector<std::optional<Rigid3>> found(scans.size());
  for (const PoseEntry& p : poses) {
    auto it = index.find(p.name);
    if (it == index.end()) it = index.find(Stem(p.name));
    if (it == index.end()) {
      if (extra_poses_allowed) continue;
      return FailedPrecondition(pose_file + ": pose for '" + p.name +
                                "', which is not one of the scans");
    }
    found[it->second] = p.world_from_sensor;
  }
  std::vector<Rigid3> out;
  out.reserve(scans.size());
  for (size_t k = 0; k < scans.size(); ++k) {
    if (!found[k]) {
      return FailedPrecondition(pose_file + ": " + std::to_string(poses.size()) + " poses for " +
                                std::to_string(scans.size()) + " scans: none for '" +
                                scans[k].name + "'");
    }
    out.push_back(*found[k]);
  }
  return out;
}

StatusOr<std::vector<Scan>> ReadScanFolder(const std::string& dir,
                                           const ReadScansOptions& options) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return NotFound(dir + ": not a folder of scans");
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.is_regular_file() && IsCloudFile(entry.path())) files.push_back(entry.path());
  }
  if (ec) return IoError(dir + ": " + ec.message());
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    return FailedPrecondition(dir + ": no scans (expected .ply, .pcd, .xyz or .txt files)");
  }
  std::vector<Scan> scans;
  std::set<std::string> names;  // unique up to the extension
  for (const fs::path& file : files) {
    cloud::ReadCloudOptions read;
    read.units = options.units;
    read.local_origin_threshold = INFINITY;  // sensor frames are small
    PERCEPT_ASSIGN_OR_RETURN(PointSet points, cloud::ReadCloud(file.string(), read));
    if (points.empty()) return FailedPrecondition(file.string() + ": the scan has no points");
    Scan scan;
    scan.name = file.stem().string();
    if (!names.insert(scan.name).second) {
      return FailedPrecondition(file.string() + ": a second scan named '" + scan.name +
                                "' (file names must differ by more than the extension)");
    }
    scan.points = std::move(points);
    scans.push_back(std::move(scan));
  }
  if (options.pose_file.empty()) return scans;
  PERCEPT_ASSIGN_OR_RETURN(std::vector<PoseEntry> poses, ReadPoseFile(options.pose_file));
  PERCEPT_ASSIGN_OR_RETURN(std::vector<Rigid3> matched,
                           PosesForScans(poses, scans, options.pose_file));
  for (size_t k = 0; k < scans.size(); ++k) {
    scans[k].world_from_sensor = matched[k];
    scans[k].has_pose = true;
  }
  return scans;
}

StatusOr<std::vector<Scan>> ReadScanGraph(const std::string& path) {
  PERCEPT_RETURN_IF_ERROR(CheckGraphLayout(path));
  octomap::ScanGraph graph;
  if (!graph.readBinary(path)) return ParseError(path + ": OctoMap could not read the scan graph");
  std::vector<Scan> scans;
  for (octomap::ScanNode* node : graph) {
    Scan scan;
    char name[32];
    std::snprintf(name, sizeof(name), "scan_%04u", node->id);
    scan.name = name;
    const size_t n = node->scan->size();
    scan.points.Resize(n);
    for (size_t i = 0; i < n; ++i) {
      const octomap::point3d& p = (*node->scan)[i];
      scan.points.positions.col(static_cast<Eigen::Index>(i)) = Eigen::Vector3d(p.x(), p.y(), p.z());
    }
    const octomath::Quaternion& q = node->pose.rot();
    const octomath::Vector3& t = node->pose.trans();
    Eigen::Quaterniond rot(q.u(), q.x(), q.y(), q.z());
    if (!(rot.norm() > 0.5)) {
      return ParseError(path + ": node " + std::to_string(node->id) +
                        " has a degenerate pose quaternion");
    }
    scan.world_from_sensor = Rigid3(rot.normalized(), Eigen::Vector3d(t.x(), t.y(), t.z()));
    scan.has_pose = true;
    scans.push_back(std::move(scan));
  }
  if (scans.empty()) return FailedPrecondition(path + ": the scan graph has no nodes");
  return scans;
}

Status WriteScanGraph(const std::string& path, const std::vector<Scan>& scans) {
  octomap::ScanGraph graph;
  std::vector<octomap::ScanNode*> nodes;
  for (const Scan& s : scans) {
    auto* cloud = new octomap::Pointcloud();  // owned by the graph
    cloud->reserve(s.points.size());
    for (Eigen::Index i = 0; i < s.points.positions.cols(); ++i) {
      const Eigen::Vector3d p = s.points.positions.col(i) + s.points.origin;
      cloud->push_back(static_cast<float>(p.x()), static_cast<float>(p.y()),
                       static_cast<float>(p.z()));
    }
    nodes.push_back(graph.addNode(cloud, ToOctomapPose(s.world_from_sensor)));
  }
  for (size_t i = 1; i < nodes.size(); ++i) {
    const Rigid3 rel = scans[i - 1].world_from_sensor.Inverse() * scans[i].world_from_sensor;
    graph.addEdge(nodes[i - 1], nodes[i], ToOctomapPose(rel));
  }
  std::ostringstream out(std::ios::binary);
  graph.writeBinary(out);
  if (!out) return IoError(path + ": OctoMap could not serialise the scan graph");
  return WriteFileAtomic(path, out.str());
}

Status CheckScanUnits(const std::vector<Scan>& scans, double max_ratio) {
  std::vector<double> extents;
  for (const Scan& s : scans) extents.push_back(ScanExtent(s));
  std::vector<double> sorted = extents;
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted.empty() ? 0 : sorted[sorted.size() / 2];
  if (!(median > 0)) return Status::Ok();
  for (size_t k = 0; k < scans.size(); ++k) {
    if (!(extents[k] > 0)) continue;
    const double ratio = std::max(extents[k] / median, median / extents[k]);
    if (ratio > max_ratio) {
      char buf[256];
      std::snprintf(buf, sizeof(buf),
                    "scan '%s' spans %.4g while the median scan spans %.4g (%.0fx): is it in "
                    "other units (`units`)?",
                    scans[k].name.c_str(), extents[k], median, ratio);
      return FailedPrecondition(buf);
    }
  }
  return Status::Ok();
}

double ScanExtent(const Scan& scan) {
  if (scan.points.empty()) return 0;
  const Eigen::Vector3d lo = scan.points.positions.rowwise().minCoeff();
  const Eigen::Vector3d hi = scan.points.positions.rowwise().maxCoeff();
  return (hi - lo).norm();
}

PointSet WorldPoints(const PointSet& sensor_points, const Rigid3& world_from_sensor) {
  PointSet out;
  out.Resize(sensor_points.size());
  const Eigen::Matrix3d r = world_from_sensor.rotation.toRotationMatrix();
  const Eigen::Vector3d t = world_from_sensor.translation + r * sensor_points.origin;
  out.positions = (r * sensor_points.positions).colwise() + t;
  return out;
}

PointSet WorldPoints(const Scan& scan) { return WorldPoints(scan.points, scan.world_from_sensor); }

}  // namespace percept::maps
