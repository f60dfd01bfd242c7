// The Stanford bunny's ground truth for tests and benchmarks (read
// independently of the code under test): ../shared/datasets/3d/bunny/
// scan_to_common_4x4.txt, one line per scan "NAME.ply m00 m01 ... m33"
// (row-major, p_common = M p_scan; see that folder's README), and seeded
// perturbations of a ground-truth pose.
#pragma once

#include <cmath>
#include <cstdint>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace percept::test {

// Scan name without ".ply" -> M. Comment ('#'), blank and malformed lines are
// skipped; an unreadable file gives an empty map (callers check the scans
// they need).
inline std::map<std::string, Eigen::Matrix4d> ReadBunnyScanToCommon(const std::string& path) {
  std::map<std::string, Eigen::Matrix4d> poses;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    std::string name;
    Eigen::Matrix4d m;
    s >> name;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) s >> m(r, c);
    if (!s) continue;
    if (name.size() > 4 && name.substr(name.size() - 4) == ".ply") name.resize(name.size() - 4);
    poses[name] = m;
  }
  return poses;
}

// `truth` moved by `angle_deg` about a random axis through `centre` and by
// `offset` metres in a random direction (same seed, same perturbation).
inline Eigen::Matrix4d PerturbedPose(const Eigen::Matrix4d& truth, const Eigen::Vector3d& centre,
                                     double angle_deg, double offset, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  const Eigen::Vector3d dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  const Eigen::Matrix3d r = Eigen::AngleAxisd(angle_deg * M_PI / 180, axis).toRotationMatrix();
  Eigen::Matrix4d p = Eigen::Matrix4d::Identity();
  p.topLeftCorner<3, 3>() = r;
  p.topRightCorner<3, 1>() = centre - r * centre + offset * dir;
  return p * truth;
}

}  // namespace percept::test
