// percept's side of tests/bench/global_vs_open3d.sh: GlobalRegistration of a
// source cloud, moved by seeded random rigid poses, onto a reference cloud
// with a known src -> ref transform.
//
//   global_registration_bench SRC REF GT_4x4 VOXEL POSES_OUT SEED...
//
// For each seed: draws the pose P (uniform rotation, translation uniform in
// [-1, 1] m per axis), writes "seed p00 ... p33" to POSES_OUT (so that the
// reference tool registers the very same clouds), registers P * src onto ref
// and prints one line
//   percept seed=S time_s=... rot_err_deg=... trans_err_m=... fitness=... success=0|1 trials=N
// with errors against GT * P^-1 (RotationErrorDeg, TranslationError: angle
// and translation of estimate * truth^-1). time_s is GlobalRegistration's
// own: downsampling, normals, FPFH, matching, RANSAC and the final polish.
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "percept/cloud/io.h"
#include "percept/cloud/registration.h"

namespace {

Eigen::Matrix4d RandomPose(uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  pose.topLeftCorner<3, 3>() =
      Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
  pose.topRightCorner<3, 1>() = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return pose;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace percept;
  if (argc < 7) {
    std::fprintf(stderr, "usage: %s SRC REF GT_4x4 VOXEL POSES_OUT SEED...\n", argv[0]);
    return 2;
  }
  StatusOr<PointSet> src = cloud::ReadCloud(argv[1]);
  StatusOr<PointSet> ref = cloud::ReadCloud(argv[2]);
  StatusOr<Eigen::Matrix4d> gt = cloud::ReadTransform(argv[3]);
  for (const Status* s : {&src.status(), &ref.status(), &gt.status()}) {
    if (!s->ok()) {
      std::fprintf(stderr, "%s\n", s->ToString().c_str());
      return 1;
    }
  }
  const double voxel = std::atof(argv[4]);
  std::ofstream poses(argv[5]);
  for (int a = 6; a < argc; ++a) {
    const uint32_t seed = static_cast<uint32_t>(std::atol(argv[a]));
    const Eigen::Matrix4d pose = RandomPose(seed);
    poses << seed;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) poses << ' ' << pose(r, c);
    poses << '\n';
    PointSet moved = *src;
    moved.positions = (pose.topLeftCorner<3, 3>() * src->positions).colwise() +
                      pose.topRightCorner<3, 1>();
    const Eigen::Matrix4d truth = *gt * pose.inverse();
    cloud::GlobalOptions options;
    options.voxel = voxel;
    options.seed = seed;
    StatusOr<cloud::RegistrationResult> r = cloud::GlobalRegistration(moved, *ref, options);
    if (!r.ok()) {
      std::fprintf(stderr, "seed %u: %s\n", seed, r.status().ToString().c_str());
      return 1;
    }
    std::printf("percept seed=%u time_s=%.4f rot_err_deg=%.4f trans_err_m=%.5f fitness=%.4f "
                "success=%d trials=%d\n",
                seed, r->time_s, cloud::RotationErrorDeg(r->transformation, truth),
                cloud::TranslationError(r->transformation, truth), r->fitness,
                r->success ? 1 : 0, r->iterations);
    std::fflush(stdout);
  }
  return 0;
}
