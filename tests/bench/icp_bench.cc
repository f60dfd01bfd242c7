// percept's and PCL's side of tests/bench/icp_vs_open3d_pcl.sh: point-to-plane
// ICP on Stanford bunny scan pairs from seeded perturbations of the ground
// truth, with the same correspondence distance and iteration cap for every
// tool.
//
//   icp_bench BUNNY_DIR OUT_DIR DISTANCE ITERATIONS SEEDS THREADS ANGLE_DEG OFFSET_M PAIR...
//
// PAIR is SOURCE:TARGET (e.g. bun045:bun000). Ground truth source -> target
// is M_target^-1 * M_source from BUNNY_DIR/scan_to_common_4x4.txt. For each
// pair the program
//   - reads both scans (cloud::ReadCloud) and estimates normals on both
//     (percept, 30 nearest neighbours, viewpoint at the scanner origin): every
//     tool gets these same normals;
//   - writes OUT_DIR/<scan>.ply (xyz + normals) for the Open3D side;
//   - draws SEEDS starts: the ground truth composed with a rotation of
//     ANGLE_DEG about a random axis through the target's centroid and a
//     translation of OFFSET_M in a random direction; appends them to
//     OUT_DIR/starts.txt as "SOURCE TARGET SEED gt(16) start(16)";
//   - runs, from each start, percept's Icp (point_to_plane) and PCL's
//     IterativeClosestPointWithNormals, in two modes:
//       converged: each tool's stopping rule, capped at ITERATIONS (percept:
//                  Open3D's rule, |d fitness| < 1e-6 and |d rmse| < 1e-6;
//                  PCL: translation step^2 < 1e-12 m^2 and rotation step
//                  cos > 1 - 1e-12, or |d MSE| < 1e-12);
//       fixed:     exactly ITERATIONS iterations (stopping rules disabled).
// and prints one line per run:
//   tool=percept mode=converged pair=bun045:bun000 seed=1 time_ms=... rot_err_deg=...
//        trans_err_mm=... iterations=... fitness=... rmse_mm=...
// Times cover the registration call only (tree building included for both,
// file reading and normals excluded). One untimed warm-up run per tool first.
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "bunny_data.h"
#include "percept/cloud/io.h"
#include "percept/cloud/normals.h"
#include "percept/cloud/registration.h"
#include "percept/core/ply.h"

namespace {

using percept::PointSet;
namespace cloud = percept::cloud;

[[noreturn]] void Die(const std::string& message) {
  std::fprintf(stderr, "icp_bench: %s\n", message.c_str());
  std::exit(1);
}

PointSet LoadWithNormals(const std::string& path) {
  percept::StatusOr<PointSet> points = cloud::ReadCloud(path);
  if (!points.ok()) Die(points.status().ToString());
  cloud::NormalOptions options;  // k = 30, viewpoint (0, 0, 0): the scanner
  const percept::Status s = cloud::EstimateNormals(&*points, options);
  if (!s.ok()) Die(s.ToString());
  return std::move(points).value();
}

pcl::PointCloud<pcl::PointNormal>::Ptr ToPcl(const PointSet& p) {
  pcl::PointCloud<pcl::PointNormal>::Ptr out(new pcl::PointCloud<pcl::PointNormal>);
  out->reserve(p.size());
  for (size_t i = 0; i < p.size(); ++i) {
    const Eigen::Vector3d x = p.World(i);
    const Eigen::Vector3f n = p.normals.col(static_cast<Eigen::Index>(i));
    if (!n.allFinite()) continue;  // PCL's point-to-plane has no NaN guard
    pcl::PointNormal q;
    q.x = static_cast<float>(x.x());
    q.y = static_cast<float>(x.y());
    q.z = static_cast<float>(x.z());
    q.normal_x = n.x();
    q.normal_y = n.y();
    q.normal_z = n.z();
    q.curvature = 0;
    out->push_back(q);
  }
  return out;
}

struct Run {
  double time_ms = 0;
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  int iterations = -1;
  double fitness = 0, rmse = 0;
};

Run RunPercept(const PointSet& src, const PointSet& tgt, const Eigen::Matrix4d& start,
               double distance, int iterations, int threads, bool fixed) {
  cloud::IcpOptions o;
  o.method = cloud::IcpMethod::kPointToPlane;
  o.max_correspondence_distance = distance;
  o.max_iterations = iterations;
  o.threads = threads;
  if (fixed) o.relative_fitness = o.relative_rmse = 0;
  const auto t0 = std::chrono::steady_clock::now();
  percept::StatusOr<cloud::RegistrationResult> r = cloud::Icp(src, tgt, start, o);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (!r.ok()) Die(r.status().ToString());
  Run run;
  run.time_ms = ms;
  run.t = r->transformation;
  run.iterations = r->iterations;
  run.fitness = r->fitness;
  run.rmse = r->inlier_rmse;
  return run;
}

// Exposes PCL's iteration counter.
class PclIcp
    : public pcl::IterativeClosestPointWithNormals<pcl::PointNormal, pcl::PointNormal, float> {
 public:
  int iterations() const { return nr_iterations_; }
};

Run RunPcl(const pcl::PointCloud<pcl::PointNormal>::Ptr& src,
           const pcl::PointCloud<pcl::PointNormal>::Ptr& tgt, const Eigen::Matrix4d& start,
           double distance, int iterations, bool fixed) {
  pcl::PointCloud<pcl::PointNormal> aligned;
  const auto t0 = std::chrono::steady_clock::now();
  PclIcp icp;
  icp.setInputSource(src);
  icp.setInputTarget(tgt);
  icp.setMaxCorrespondenceDistance(distance);
  icp.setMaximumIterations(iterations);
  if (fixed) {
    icp.setTransformationEpsilon(-1);  // never "similar"
    icp.setTransformationRotationEpsilon(2);
    icp.getConvergeCriteria()->setAbsoluteMSE(-1);
  } else {
    icp.setTransformationEpsilon(1e-12);
    icp.setTransformationRotationEpsilon(1 - 1e-12);
  }
  icp.align(aligned, start.cast<float>());
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  Run run;
  run.time_ms = ms;
  run.t = icp.getFinalTransformation().cast<double>();
  run.iterations = icp.iterations();
  return run;
}

void Print(const char* tool, const char* mode, const std::string& pair, uint32_t seed,
           const Run& run, const Eigen::Matrix4d& truth, const PointSet& src, const PointSet& tgt,
           double distance) {
  // Fitness and RMSE by the same code for every tool.
  const cloud::RegistrationResult e = cloud::EvaluateRegistration(src, tgt, run.t, distance);
  std::printf(
      "tool=%s mode=%s pair=%s seed=%u time_ms=%.2f rot_err_deg=%.5f trans_err_mm=%.4f "
      "iterations=%d fitness=%.5f rmse_mm=%.4f\n",
      tool, mode, pair.c_str(), seed, run.time_ms, cloud::RotationErrorDeg(run.t, truth),
      1e3 * cloud::TranslationError(run.t, truth), run.iterations, e.fitness, 1e3 * e.inlier_rmse);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 10) {
    std::fprintf(stderr,
                 "usage: %s BUNNY_DIR OUT_DIR DISTANCE ITERATIONS SEEDS THREADS ANGLE_DEG "
                 "OFFSET_M SOURCE:TARGET...\n",
                 argv[0]);
    return 2;
  }
  const std::string dir = argv[1], out = argv[2];
  const double distance = std::atof(argv[3]);
  const int iterations = std::atoi(argv[4]);
  const int seeds = std::atoi(argv[5]);
  const int threads = std::atoi(argv[6]);
  const double angle = std::atof(argv[7]);
  const double offset = std::atof(argv[8]);
  const std::map<std::string, Eigen::Matrix4d> scan_poses =
      percept::test::ReadBunnyScanToCommon(dir + "/scan_to_common_4x4.txt");
  std::map<std::string, PointSet> scans;
  std::ofstream starts(out + "/starts.txt");
  bool warmed = false;
  for (int a = 9; a < argc; ++a) {
    const std::string pair = argv[a];
    const size_t colon = pair.find(':');
    if (colon == std::string::npos) Die("bad pair '" + pair + "' (want SOURCE:TARGET)");
    const std::string sn = pair.substr(0, colon), tn = pair.substr(colon + 1);
    for (const std::string& name : {sn, tn}) {
      if (scans.count(name)) continue;
      scans[name] = LoadWithNormals(dir + "/" + name + ".ply");
      const std::string ply = percept::PointSetToPly(scans[name], /*binary=*/true);
      std::ofstream f(out + "/" + name + ".ply", std::ios::binary);
      f.write(ply.data(), static_cast<std::streamsize>(ply.size()));
      if (!f) Die("cannot write " + out + "/" + name + ".ply");
    }
    if (!scan_poses.count(sn) || !scan_poses.count(tn)) Die("no pose for " + pair);
    const Eigen::Matrix4d truth = scan_poses.at(tn).inverse() * scan_poses.at(sn);
    const PointSet& src = scans[sn];
    const PointSet& tgt = scans[tn];
    const auto psrc = ToPcl(src);
    const auto ptgt = ToPcl(tgt);
    const Eigen::Vector3d centre = tgt.positions.rowwise().mean() + tgt.origin;
    if (!warmed) {
      RunPercept(src, tgt, truth, distance, iterations, threads, false);
      RunPcl(psrc, ptgt, truth, distance, iterations, false);
      warmed = true;
    }
    for (int seed = 1; seed <= seeds; ++seed) {
      const Eigen::Matrix4d start =
          percept::test::PerturbedPose(truth, centre, angle, offset, static_cast<uint32_t>(seed));
      starts << sn << ' ' << tn << ' ' << seed;
      starts.precision(17);
      for (const Eigen::Matrix4d* m : {&truth, &start})
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < 4; ++c) starts << ' ' << (*m)(r, c);
      starts << '\n';
      for (const bool fixed : {false, true}) {
        const char* mode = fixed ? "fixed" : "converged";
        Print("percept", mode, pair, static_cast<uint32_t>(seed),
              RunPercept(src, tgt, start, distance, iterations, threads, fixed), truth, src, tgt,
              distance);
        Print("pcl", mode, pair, static_cast<uint32_t>(seed),
              RunPcl(psrc, ptgt, start, distance, iterations, fixed), truth, src, tgt, distance);
      }
    }
  }
  starts.flush();
  if (!starts) Die("cannot write " + out + "/starts.txt");
  return 0;
}
