// percept: the command line. Subcommands are thin wrappers over pipelines.
// Exit codes: 0 success, 1 runtime failure, 2 usage or config error,
// 130 interrupted (SIGINT).
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "percept/core/atomic_file.h"
#include "percept/core/logging.h"
#include "percept/core/strings.h"
#include "percept/optim/bal.h"
#include "percept/pipeline/config.h"
#include "percept/pipeline/runner.h"
#include "percept/stages/cloud.h"
#include "percept/stages/core.h"
#include "percept/stages/features.h"
#include "percept/stages/maps.h"
#include "percept/stages/recognition3d.h"
#include "percept/stages/geometry.h"
#include "percept/stages/optim.h"
#include "percept/stages/recognition2d.h"
#include "percept/stages/sfm.h"
#include "cloud_commands.h"
#include "map_commands.h"
#include "recognize3d_commands.h"
#include "recognition_commands.h"
#include "reconstruct.h"

namespace {

using percept::pipeline::ConfigOverrides;
using percept::pipeline::LoadResult;
using percept::pipeline::StageRegistry;

constexpr int kUsageError = 2;

void OnSigint(int) {
  static volatile sig_atomic_t count = 0;
  if (++count > 1) _exit(130);
  percept::pipeline::RequestCancel();
  const char msg[] =
      "\npercept: interrupted; stopping at the next safe point (press Ctrl-C again to abort)\n";
  ssize_t ignored = write(STDERR_FILENO, msg, sizeof(msg) - 1);
  (void)ignored;
}

void InstallSigint() {
  struct sigaction sa;
  std::memset(&sa, 0, sizeof(sa));
  sa.sa_handler = OnSigint;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

int PrintErrors(const LoadResult& result) {
  for (const auto& e : result.errors) std::cerr << e.ToString() << "\n";
  std::cerr << "percept: " << result.errors.size() << " error"
            << (result.errors.size() == 1 ? "" : "s") << " in the config; nothing was run\n";
  return kUsageError;
}

std::string Fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

std::string MetricsLine(const nlohmann::json& metrics) {
  std::vector<std::string> parts;
  for (auto it = metrics.begin(); it != metrics.end() && parts.size() < 6; ++it) {
    if (it->is_number_integer()) {
      parts.push_back(it.key() + "=" + std::to_string(it->get<int64_t>()));
    } else if (it->is_number_float()) {
      char buf[64];
      std::snprintf(buf, sizeof(buf), "%.4g", it->get<double>());
      parts.push_back(it.key() + "=" + buf);
    } else if (it->is_object() && it->contains("median") && (*it)["median"].is_number()) {
      char buf[64];
      std::snprintf(buf, sizeof(buf), "%.4g", (*it)["median"].get<double>());
      parts.push_back(it.key() + ".median=" + buf);
    }
  }
  return percept::Join(parts, " ");
}

void PrintSummary(const percept::pipeline::RunReport& report) {
  int ran = 0, cached = 0;
  for (const auto& s : report.stages) {
    ran += s.status == "ran";
    cached += s.status == "cached";
  }
  std::cout << "\npercept: " << report.stages.size() << " stage"
            << (report.stages.size() == 1 ? "" : "s") << " in " << Fixed(report.wall_s, 1)
            << " s (" << ran << " ran, " << cached << " cached)\n";
  for (const auto& s : report.stages) {
    std::string name = s.id;
    name.resize(std::max<size_t>(name.size(), 18), ' ');
    std::string status = s.status;
    status.resize(std::max<size_t>(status.size(), 9), ' ');
    std::cout << "  " << name << status;
    if (s.status == "ran") {
      std::cout << Fixed(s.wall_s, 2) << " s, peak " << Fixed(s.peak_rss_mb, 0) << " MB  ";
    }
    std::cout << MetricsLine(s.metrics) << "\n";
  }
  namespace fs = std::filesystem;
  const std::string& ws = report.workspace;
  std::cout << "outputs in " << ws << "\n";
  std::cout << "  report   " << ws << "/report.json\n";
  if (fs::exists(ws + "/sparse/0")) std::cout << "  model    " << ws << "/sparse/0\n";
  if (fs::exists(ws + "/points.ply")) std::cout << "  points   " << ws << "/points.ply\n";
}

// What the mapper did, after a run with an sfm stage (ran or cached).
void PrintSfmSummary(const percept::pipeline::RunReport& report) {
  for (const auto& s : report.stages) {
    if (s.type != "sfm" || !s.metrics.contains("images_registered")) continue;
    const auto& m = s.metrics;
    std::cout << "sfm: " << m.value("images_registered", 0) << " of " << m.value("images_total", 0)
              << " images registered in " << m.value("models", nlohmann::json::array()).size()
              << " model(s); largest: " << m.value("points", 0) << " points, mean track length "
              << Fixed(m.value("mean_track_length", 0.0), 2) << ", mean reprojection error "
              << Fixed(m.value("mean_reprojection_error_px", 0.0), 3) << " px\n";
    for (const auto& u : m.value("unregistered", nlohmann::json::array())) {
      std::cout << "  not registered: " << u.value("name", "?") << ": " << u.value("reason", "?")
                << "\n";
    }
  }
  for (const auto& s : report.stages) {
    if (s.type != "evaluate" || !s.metrics.contains("center_error")) continue;
    const auto& m = s.metrics;
    std::cout << "evaluate: " << m.value("matched_images", 0) << " of "
              << m.value("ground_truth_images", 0) << " ground-truth cameras matched; median centre error "
              << m["center_error"].value("median", 0.0) << ", median rotation error "
              << Fixed(m["rotation_error_deg"].value("median", 0.0), 4) << " deg";
    if (m.contains("shared_rotation_deg") && m.contains("relative_rotation_error_deg")) {
      std::cout << " (shared by all cameras " << Fixed(m.value("shared_rotation_deg", 0.0), 4)
                << " deg; relative rotations between cameras, median error "
                << Fixed(m["relative_rotation_error_deg"].value("median", 0.0), 4) << " deg)";
    }
    if (m.value("alignment_rotation_sigma_deg", 0.0) > 0) {
      std::cout << "; the centres fix the alignment's rotation to "
                << Fixed(m.value("alignment_rotation_sigma_deg", 0.0), 4) << " deg (1 sigma)";
    }
    std::cout << "\n";
  }
}

// Large image buffers (SIFT's doubled-resolution pyramid is over 1 GB for a
// 3072x2048 photo) are allocated and freed per image. With 4 KB pages every
// new buffer costs hundreds of thousands of first-touch page faults, which on
// virtual machines dominate the run time; glibc's malloc can back them with
// transparent huge pages instead, but only when told at process start. So
// percept re-executes itself once with GLIBC_TUNABLES=glibc.malloc.hugetlb=1
// (measured: SIFT on 3 full-resolution Herz-Jesu images, one thread, 16.1 s
// -> 7.2 s). PERCEPT_NO_HUGEPAGES=1 turns this off.
void EnableHugePagesAndReexec(char** argv) {
  if (std::getenv("PERCEPT_NO_HUGEPAGES") != nullptr) return;
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  const std::string current = tunables ? tunables : "";
  if (current.find("glibc.malloc.hugetlb") != std::string::npos) return;
  const std::string value = current.empty() ? "glibc.malloc.hugetlb=1"
                                            : current + ":glibc.malloc.hugetlb=1";
  if (setenv("GLIBC_TUNABLES", value.c_str(), 1) != 0) return;
  execv("/proc/self/exe", argv);
  // exec failed: carry on with the default allocator.
}

// `percept ba`: solve a BAL problem. Exit 2 when the file cannot be read or
// parsed, 1 when the solve fails, 130 when interrupted.
struct BaArgs {
  std::string bal, out, loss = "trivial";
  int threads = 0, max_iterations = 100;
  double loss_scale = 1.0;
};

int RunBa(const BaArgs& a) {
  auto loaded = percept::optim::ReadBalProblem(a.bal);
  if (!loaded.ok()) {
    std::cerr << "percept ba: " << loaded.status().message() << "\n";
    return kUsageError;
  }
  percept::optim::BalProblem problem = std::move(loaded).value();
  percept::optim::BundleAdjustmentOptions options;
  options.loss = *percept::optim::LossTypeFromName(a.loss);
  options.loss_scale = a.loss_scale;
  options.max_iterations = a.max_iterations;
  options.num_threads = a.threads;
  const std::atomic<bool>* cancel = percept::pipeline::CancelFlag();
  options.cancelled = [cancel] { return cancel->load(); };
  std::cout << "percept ba: " << a.bal << ": " << problem.cameras.size() << " cameras, "
            << problem.points.size() << " points, " << problem.observations.size() << " observations\n";
  InstallSigint();
  const auto solved = percept::optim::SolveBalProblem(&problem, options);
  if (!solved.ok()) {
    std::cerr << "percept ba: " << solved.status().message() << "\n";
    return percept::ExitCodeFor(solved.status());
  }
  const auto& r = *solved;
  char line[256];
  std::snprintf(line, sizeof(line), "  cost        %.6e -> %.6e (0.5 * sum of squared residuals)\n",
                r.initial_cost, r.final_cost);
  std::cout << line;
  std::snprintf(line, sizeof(line), "  rms         %.4f -> %.4f px\n", r.initial_rms_px, r.final_rms_px);
  std::cout << line << "  iterations  " << r.iterations << "\n"
            << "  time        " << Fixed(r.time_s, 2) << " s\n"
            << "  solver      " << r.solver << ", " << r.num_threads << " thread"
            << (r.num_threads == 1 ? "" : "s") << ", loss " << a.loss << "\n"
            << "  termination " << r.termination << "\n";
  if (!r.success) {
    std::cerr << "percept ba: the solver failed: " << r.termination << "\n";
    return 1;
  }
  if (!a.out.empty()) {
    const percept::Status st = percept::optim::WriteBalProblem(problem, a.out);
    if (!st.ok()) {
      std::cerr << "percept ba: " << st.message() << "\n";
      return 1;
    }
    std::cout << "  wrote       " << a.out << "\n";
  }
  return 0;
}

}  // namespace

// --threads, as every command that computes takes it.
void AddThreadsOption(CLI::App* command, int* threads) {
  command->add_option("--threads", *threads, "worker threads; 0 = all cores")
      ->check(CLI::NonNegativeNumber);
}

// --workspace and --threads of the commands that run a generated pipeline.
void AddGeneratedRunOptions(CLI::App* command, std::string* workspace, int* threads) {
  command->add_option("--workspace", *workspace,
                      "keep the run in this folder (default: a temporary folder, removed)");
  AddThreadsOption(command, threads);
}

// A command that builds a pipeline (yaml), runs it in its workspace, then
// copies its results where the user asked (finish).
struct GeneratedCommand {
  const char* name;
  std::string* workspace;
  std::function<std::string(std::string* error)> yaml;
  std::function<int(const percept::pipeline::RunReport&)> finish;
};

int main(int argc, char** argv) {
  EnableHugePagesAndReexec(argv);
  CLI::App app{"percept: structure from motion, point clouds, maps and recognition, "
               "driven by one YAML pipeline"};
  app.require_subcommand(1);
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));

  std::string config_path, workspace, from, only;
  std::vector<std::string> sets;
  int threads = -1;
  bool force = false;
  auto* run = app.add_subcommand("run", "run a pipeline config");
  run->add_option("config", config_path, "the YAML pipeline")->required();
  run->add_option("--workspace", workspace, "workspace folder (overrides the config's)");
  run->add_option("--set", sets, "override a parameter: STAGE.KEY=VALUE (repeatable)");
  AddThreadsOption(run, &threads);
  run->add_flag("--force", force, "rerun every stage, ignoring the cache");
  run->add_option("--from", from, "rerun this entry and every later one");
  run->add_option("--only", only, "run only this entry (its inputs must exist)");
  run->get_option("--from")->excludes(run->get_option("--only"));

  auto* validate = app.add_subcommand("validate", "check a config without running it");
  validate->add_option("config", config_path, "the YAML pipeline")->required();
  validate->add_option("--set", sets, "override a parameter: STAGE.KEY=VALUE (repeatable)");
  validate->add_option("--workspace", workspace, "workspace folder");

  std::string stage_name;
  bool markdown = false;
  auto* stages = app.add_subcommand("stages", "list the stages, or describe one");
  stages->add_option("name", stage_name, "a stage type");
  stages->add_flag("--markdown", markdown, "print the reference of every stage as Markdown");

  app.add_subcommand("version", "print the version");

  BaArgs ba_args;
  auto* ba = app.add_subcommand("ba", "solve a Bundle-Adjustment-in-the-Large problem (text or .bz2)");
  ba->add_option("--bal", ba_args.bal, "the BAL problem file")->required();
  ba->add_option("--out", ba_args.out, "write the solved problem here (BAL text)");
  AddThreadsOption(ba, &ba_args.threads);
  ba->add_option("--max-iterations", ba_args.max_iterations, "iteration cap")->check(CLI::NonNegativeNumber);
  ba->add_option("--loss", ba_args.loss, "robust loss")
      ->check(CLI::IsMember({"trivial", "soft_l1", "huber", "cauchy"}));
  ba->add_option("--loss-scale", ba_args.loss_scale, "robust loss scale in pixels")
      ->check(CLI::PositiveNumber);

  percept::app::ReconstructArgs rec_args;
  auto* reconstruct = app.add_subcommand(
      "reconstruct",
      "structure from motion on a folder of images: features, matching, verification, sfm, "
      "bundle adjustment, export (WORKSPACE/sparse/0, WORKSPACE/points.ply)");
  reconstruct->add_option("--images", rec_args.images, "the folder of images")->required();
  reconstruct->add_option("--workspace", rec_args.workspace, "the output folder")->required();
  reconstruct->add_option("--camera-model", rec_args.camera_model,
                          "SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL or OPENCV "
                          "(default SIMPLE_RADIAL, or PINHOLE with --intrinsics)");
  reconstruct->add_option("--intrinsics", rec_args.intrinsics,
                          "known intrinsics fx,fy,cx,cy in pixels (COLMAP convention); held fixed")
      ->delimiter(',');
  reconstruct->add_flag("--single-camera", rec_args.single_camera, "all images share one camera");
  reconstruct->add_option("--ground-truth", rec_args.ground_truth,
                          "evaluate the cameras against this ground truth (Strecha folder, COLMAP "
                          "model or Middlebury *_par.txt)");
  AddThreadsOption(reconstruct, &threads);
  reconstruct->add_flag("--force", force, "rerun every stage, ignoring the cache");

  percept::app::AlignArgs align_args;
  auto* align = app.add_subcommand(
      "align", "register a source cloud onto a target (global and/or ICP); writes the 4x4");
  align->add_option("--source", align_args.source, "the cloud (or mesh) to move");
  align->add_option("--target", align_args.target, "the cloud that stays fixed");
  align->add_option("--scans", align_args.scans,
                    "instead of --source/--target: a folder of scans to align together "
                    "(sequential pairs, loop closures, pose graph); --out is then a folder");
  align->add_option("--poses", align_args.poses,
                    "with --scans: a start for each scan, `name tx ty tz qx qy qz qw` per line");
  align->add_option("--ground-truth", align_args.ground_truth,
                    "with --scans: true poses (same format); reports the ATE");
  align->add_option("--voxel", align_args.voxel,
                    "with --scans: matching voxel in metres (0: 1/100 of the median scan extent)")
      ->check(CLI::NonNegativeNumber);
  align->add_option("--init", align_args.init,
                    "identity, global (FPFH + RANSAC), or a 4x4 row-major matrix file; with "
                    "--scans, global unless --poses is given");
  align->add_option("--method", align_args.method, "ICP variant")
      ->check(CLI::IsMember({"point_to_plane", "point_to_point", "gicp"}));
  align->add_option("--max-distance", align_args.max_distance,
                    "ICP correspondence distance in metres (0: the target's diagonal / 50)")
      ->check(CLI::NonNegativeNumber);
  align->add_option("--kernel", align_args.kernel, "robust ICP kernel")
      ->check(CLI::IsMember({"none", "huber", "tukey"}));
  align->add_option("--max-iterations", align_args.max_iterations, "ICP iteration cap")
      ->check(CLI::PositiveNumber);
  align->add_option("--min-fitness", align_args.min_fitness,
                    "fail when the inlier fraction is below this (--scans: refuse such pairs; "
                    "default 0.3 there)")
      ->check(CLI::Range(0.0, 1.0))
      ->each([&](const std::string&) { align_args.min_fitness_given = true; });
  align->add_option("--units", align_args.units, "units of both files")
      ->check(CLI::IsMember({"m", "cm", "mm"}));
  align->add_option("--out", align_args.out,
                    "write the 4x4 source -> target matrix here (with --scans: a folder for "
                    "poses.txt, graph.g2o, merged.ply, scans.json)")
      ->required();
  align->add_option("--aligned-out", align_args.aligned_out,
                    "write the moved source here (.ply, .pcd or .xyz)");
  AddGeneratedRunOptions(align, &align_args.workspace, &threads);

  percept::app::SegmentArgs segment_args;
  auto* segment = app.add_subcommand(
      "segment",
      "segment a cloud: table top (plane + objects), RANSAC or EM planes, clusters, smooth regions, "
      "the object around a seed (min-cut) or airborne ground");
  segment->add_option("--cloud", segment_args.cloud, "the cloud file")->required();
  segment->add_option("--out", segment_args.out,
                      "folder for labelled.ply, segment_NNN.ply and segments.json")
      ->required();
  segment->add_option("--method", segment_args.method, "segmentation method")
      ->check(CLI::IsMember(
          {"table_top", "planes", "em_planes", "euclidean", "region_growing", "min_cut", "ground"}));
  segment->add_option("--seed", segment_args.seed, "min_cut: a point on the object, x,y,z")
      ->delimiter(',')
      ->expected(3);
  segment->add_option("--radius", segment_args.radius,
                      "min_cut: a little above the object's horizontal radius (metres)")
      ->check(CLI::PositiveNumber);
  segment->add_option("--plane-distance", segment_args.plane_distance,
                      "RANSAC plane inlier distance in metres")
      ->check(CLI::PositiveNumber);
  segment->add_option("--cluster-tolerance", segment_args.cluster_tolerance,
                      "points closer than this (metres) join a cluster")
      ->check(CLI::PositiveNumber);
  segment->add_option("--min-cluster-size", segment_args.min_cluster_size,
                      "smaller clusters are dropped")
      ->check(CLI::PositiveNumber);
  segment->add_option("--units", segment_args.units, "units of the file")
      ->check(CLI::IsMember({"m", "cm", "mm"}));
  AddGeneratedRunOptions(segment, &segment_args.workspace, &threads);

  percept::app::CompareArgs compare_args;
  auto* compare = app.add_subcommand(
      "compare", "conformity control: align a test cloud to a reference and map the deviations");
  compare->add_option("--test", compare_args.test, "the cloud to check")->required();
  compare->add_option("--reference", compare_args.reference, "the reference cloud (or mesh)")
      ->required();
  compare->add_option("--out", compare_args.out,
                      "folder for deviations.ply, histogram.png, stats.json, transform.txt")
      ->required();
  compare->add_flag("--no-align", compare_args.no_align, "the clouds are already aligned");
  compare->add_option("--max-distance", compare_args.max_distance,
                      "ICP correspondence distance in metres (0: the reference's diagonal / 20)")
      ->check(CLI::NonNegativeNumber);
  compare->add_option("--outside-distance", compare_args.outside_distance,
                      "test points farther than this from the reference are left out (0: none)")
      ->check(CLI::NonNegativeNumber);
  compare->add_option("--units", compare_args.units, "units of both files")
      ->check(CLI::IsMember({"m", "cm", "mm"}));
  AddGeneratedRunOptions(compare, &compare_args.workspace, &threads);

  percept::app::DetectPartsArgs detect_args;
  auto* detect = app.add_subcommand(
      "detect-parts",
      "detect objects as parts on springs (deformable part models) in a folder of images");
  detect->add_option("--model", detect_args.model,
                     "part model: percept JSON (train-parts) or OpenCV dpm XML (inriaperson.xml)")
      ->required();
  detect->add_option("--images", detect_args.images, "folder of images")->required();
  detect->add_option("--out", detect_args.out, "write detections.json here")->required();
  detect->add_option("--visualize", detect_args.visualize,
                     "folder for PNGs with boxes, parts and springs drawn");
  auto* threshold_opt = detect->add_option("--threshold", detect_args.threshold,
                                           "score threshold (default: the model's)");
  detect->add_option("--max-detections", detect_args.max_detections,
                     "per image, best first; 0 = all")
      ->check(CLI::NonNegativeNumber);
  detect->add_option("--nms", detect_args.nms,
                     "non-maximum suppression overlap: first (intersection over the weaker box, "
                     "voc-release's) or union (IoU)")
      ->check(CLI::IsMember({"first", "union"}));
  detect->add_option("--nms-overlap", detect_args.nms_overlap,
                     "drop a detection overlapping a better one by more than this (default 0.5)")
      ->check(CLI::Range(0.0, 1.0));
  detect->add_flag("--box-prediction", detect_args.box_prediction,
                   "report the box the model's box regression predicts (voc-release5's bboxpred) "
                   "instead of the root's");
  AddGeneratedRunOptions(detect, &detect_args.workspace, &threads);

  percept::app::LandmarksArgs landmarks_args;
  auto* landmarks = app.add_subcommand(
      "landmarks", "locate 68 facial landmarks per image with a trained landmark model");
  landmarks->add_option("--model", landmarks_args.model, "model from `percept train-landmarks`")->required();
  landmarks->add_option("--images", landmarks_args.images, "folder of images")->required();
  landmarks->add_option("--out", landmarks_args.out, "folder for NAME.pts and summary.json")->required();
  landmarks->add_flag("--visualize", landmarks_args.visualize, "also write NAME.png with the points drawn");
  AddGeneratedRunOptions(landmarks, &landmarks_args.workspace, &threads);

  percept::app::MapArgs map_args;
  auto* map = app.add_subcommand(
      "map", "scans with odometry -> graph SLAM (ICP + loop closure) and an OctoMap occupancy map");
  map->add_option("--scans", map_args.scans, "folder of scans (.ply, .pcd, .xyz; sensor frame)");
  map->add_option("--poses", map_args.poses,
                  "pose file for --scans: `name tx ty tz qx qy qz qw` per line (sensor -> world)");
  map->add_option("--graph", map_args.graph, "OctoMap scan graph (.graph) instead of --scans");
  map->add_option("--out", map_args.out,
                  "folder for poses.txt, graph.g2o, merged.ply and one folder per map")
      ->required();
  map->add_option("--resolution", map_args.resolution, "map resolution in metres")
      ->check(CLI::Range(1e-4, 100.0));
  map->add_option("--max-range", map_args.max_range,
                  "occupancy map: rays are cut at this range in metres (-1: unlimited)")
      ->check(CLI::Range(-1.0, 1e6));
  map->add_option("--maps", map_args.maps, "maps to build: occupancy,elevation,mls");
  map->add_option("--ground-truth", map_args.ground_truth,
                  "ground-truth pose file: reports the ATE and RPE");
  map->add_option("--units", map_args.units, "units of the scan files")
      ->check(CLI::IsMember({"m", "cm", "mm"}));
  map->add_flag("--no-optimize", map_args.no_optimize,
                "take the poses as given (no scan matching), as graph2tree does");
  AddGeneratedRunOptions(map, &map_args.workspace, &threads);

  percept::app::RecognizeArgs recognize_args;
  auto* recognize = app.add_subcommand(
      "recognize", "find rigid models (CAD meshes or model clouds) in a scene cloud: 6-DoF poses");
  recognize->add_option("--scene", recognize_args.scene, "scene cloud (.ply, .pcd, .xyz)")->required();
  recognize->add_option("--models", recognize_args.models,
                        "a model file or a folder of them (meshes or clouds)")
      ->required();
  recognize->add_option("--out", recognize_args.out,
                        "folder for detections.json and scene_detections.ply")
      ->required();
  recognize->add_option("--method", recognize_args.method,
                        "local (keypoints, local descriptors) or global (table plane, clusters, "
                        "VFH, ESF or CVFH against rendered views; needs --viewpoint x,y,z)")
      ->check(CLI::IsMember({"local", "global"}));
  recognize->add_option("--global-descriptor", recognize_args.global_descriptor,
                        "--method global: vfh, esf or cvfh")
      ->check(CLI::IsMember({"vfh", "esf", "cvfh"}));
  recognize->add_option("--view-subdivisions", recognize_args.view_subdivisions,
                        "--method global: views on an icosahedron subdivided this often (0: 12, "
                        "1: 42, 2: 162); a library's views must agree")
      ->check(CLI::Range(0, 3));
  recognize->add_option("--grouping", recognize_args.grouping,
                        "--method local: consistency (geometric) or hough (votes in SHOT's frames)")
      ->check(CLI::IsMember({"consistency", "hough"}));
  recognize->add_option("--keypoints", recognize_args.keypoints, "uniform, iss, lsp or harris")
      ->check(CLI::IsMember({"uniform", "iss", "lsp", "harris"}));
  recognize->add_option("--descriptor", recognize_args.descriptor, "shot, fpfh, spin, pfh or 3dsc")
      ->check(CLI::IsMember({"shot", "fpfh", "spin", "pfh", "3dsc"}));
  recognize->add_option("--units", recognize_args.units, "units of the model files")
      ->check(CLI::IsMember({"m", "cm", "mm"}));
  recognize->add_option("--scene-units", recognize_args.scene_units, "units of the scene file")
      ->check(CLI::IsMember({"m", "cm", "mm"}));
  recognize->add_option("--viewpoint", recognize_args.viewpoint,
                        "the sensor as x,y,z in scene coordinates, or 'outward' for a scene "
                        "fused from several views");
  recognize->add_option("--keypoint-radius", recognize_args.keypoint_radius,
                        "model keypoint cell in metres (0: model diameter / 20)")
      ->check(CLI::Range(0.0, 1e3));
  recognize->add_option("--scene-keypoint-radius", recognize_args.scene_keypoint_radius,
                        "scene keypoint cell in metres (0: the model keypoint radius)")
      ->check(CLI::Range(0.0, 1e3));
  recognize->add_option("--descriptor-radius", recognize_args.descriptor_radius,
                        "descriptor support radius in metres (0: model diameter / 5)")
      ->check(CLI::Range(0.0, 1e3));
  AddGeneratedRunOptions(recognize, &recognize_args.workspace, &threads);

  percept::app::Train3dArgs train3d_args;
  auto* train3d = app.add_subcommand(
      "train-3d",
      "build a 3D model library once (surfaces, keypoints, descriptors, rendered views) for recognize");
  train3d->add_option("--models", train3d_args.models, "a model file or a folder of them")->required();
  train3d->add_option("--out", train3d_args.out, "the library file to write")->required();
  train3d->add_option("--units", train3d_args.units, "units of the model files")
      ->check(CLI::IsMember({"m", "cm", "mm"}));
  train3d->add_option("--keypoints", train3d_args.keypoints, "uniform, iss, lsp or harris")
      ->check(CLI::IsMember({"uniform", "iss", "lsp", "harris"}));
  train3d->add_option("--descriptor", train3d_args.descriptor, "shot, fpfh, spin, pfh or 3dsc")
      ->check(CLI::IsMember({"shot", "fpfh", "spin", "pfh", "3dsc"}));
  train3d->add_option("--keypoint-radius", train3d_args.keypoint_radius,
                      "keypoint cell in metres (0: model diameter / 20)")
      ->check(CLI::Range(0.0, 1e3));
  train3d->add_option("--descriptor-radius", train3d_args.descriptor_radius,
                      "descriptor support radius in metres (0: model diameter / 5)")
      ->check(CLI::Range(0.0, 1e3));
  train3d->add_option("--global-descriptor", train3d_args.global_descriptor,
                      "views for recognize --method global: vfh, esf, cvfh or none")
      ->check(CLI::IsMember({"vfh", "esf", "cvfh", "none"}));
  train3d->add_option("--view-subdivisions", train3d_args.view_subdivisions,
                      "views on an icosahedron subdivided this often (0: 12, 1: 42, 2: 162)")
      ->check(CLI::Range(0, 3));
  AddThreadsOption(train3d, &train3d_args.threads);

  percept::app::TrainLandmarksArgs train_lm_args;
  auto* train_lm = app.add_subcommand(
      "train-landmarks", "train a landmark model on NAME.jpg + NAME.pts pairs (68 lines x y)");
  train_lm->add_option("--images", train_lm_args.images, "folder of annotated images")->required();
  train_lm->add_option("--out", train_lm_args.out, "write the model here")->required();
  train_lm->add_option("--config", train_lm_args.config,
                       "YAML of training options (method: sdm|ccsm|psm|asm, tree: mst|star|chain, patch, "
                       "final_iterations, salient_points, lambdas, validation_faces, face_cascade, "
                       "regression_stages, regression_cells, regression_grid, regression_folds, perturbations, "
                       "ridges, mirror, local_cells, local_grid, shape_pull)");
  AddThreadsOption(train_lm, &train_lm_args.threads);

  percept::app::TrainPartsArgs train_parts_args;
  auto* train_parts = app.add_subcommand(
      "train-parts",
      "train a part model on NAME.jpg + NAME.parts (a box and named part centres), or a face model "
      "(root + 9 landmark-group parts) on NAME.jpg + NAME.pts (68 points)");
  train_parts->add_option("--images", train_parts_args.images, "folder of annotated images")->required();
  train_parts->add_option("--negatives", train_parts_args.negatives, "folder of images without the object")
      ->required();
  train_parts->add_option("--out", train_parts_args.out, "write the model (percept JSON) here")->required();
  train_parts->add_option("--config", train_parts_args.config,
                          "YAML of training options (name, components, root_cells, part_cells, svm_c, mining_rounds, "
                          "random_negatives, hard_negatives, max_negative_side, min_threshold, "
                          "false_detections_per_image, latent_parts, latent_rounds, latent_search, "
                          "latent_joint_rounds)");
  AddThreadsOption(train_parts, &train_parts_args.threads);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kUsageError;
  }
  percept::InitLogging(log_level);
  detect_args.has_threshold = threshold_opt->count() > 0;

  StageRegistry registry;
  percept::Status reg = percept::stages::RegisterCoreStages(registry);
  if (reg.ok()) reg = percept::stages::RegisterFeaturesStages(registry);
  if (reg.ok()) reg = percept::stages::RegisterGeometryStages(registry);
  if (reg.ok()) reg = percept::stages::RegisterOptimStages(registry);
  if (reg.ok()) reg = percept::stages::RegisterSfmStages(registry);
  if (reg.ok()) reg = percept::stages::RegisterCloudStages(registry);
  if (reg.ok()) reg = percept::stages::RegisterRecognition2dStages(registry);
  if (reg.ok()) reg = percept::stages::RegisterMapsStages(registry);
  if (reg.ok()) reg = percept::stages::RegisterRecognition3dStages(registry);
  if (!reg.ok()) {
    std::cerr << "percept: internal error: " << reg.message() << "\n";
    return 1;
  }

  try {
    if (app.got_subcommand("version")) {
      std::cout << "percept " << PERCEPT_VERSION << "\n";
      return 0;
    }
    if (app.got_subcommand("ba")) return RunBa(ba_args);
    if (app.got_subcommand("train-landmarks")) return percept::app::RunTrainLandmarks(train_lm_args);
    if (app.got_subcommand("train-parts")) return percept::app::RunTrainParts(train_parts_args);
    if (app.got_subcommand("train-3d")) return percept::app::RunTrain3d(train3d_args);
    if (app.got_subcommand("stages")) {
      if (markdown) {
        std::cout << percept::pipeline::StagesMarkdown(registry);
        return 0;
      }
      if (!stage_name.empty()) {
        const auto* def = registry.Find(stage_name);
        if (def == nullptr) {
          std::string msg = "percept: unknown stage '" + stage_name + "'";
          const std::string near = percept::ClosestMatch(stage_name, registry.Types());
          if (!near.empty()) msg += "; did you mean '" + near + "'?";
          std::cerr << msg << "\n";
          return kUsageError;
        }
        std::cout << percept::pipeline::StageHelp(*def);
        return 0;
      }
      for (const auto& [type, def] : registry.defs()) {
        std::string name = type;
        name.resize(std::max<size_t>(name.size(), 16), ' ');
        std::cout << name << " " << def.summary << "\n";
      }
      return 0;
    }

    ConfigOverrides overrides;
    overrides.sets = sets;
    if (!workspace.empty()) overrides.workspace = workspace;
    if (threads >= 0) overrides.threads = threads;
    LoadResult loaded;
    std::string temporary_workspace;  // removed at the end (cloud commands without --workspace)
    struct RemoveAtExit {
      std::string* path;
      ~RemoveAtExit() {
        std::error_code ec;
        if (!path->empty()) std::filesystem::remove_all(*path, ec);
      }
    } remove_at_exit{&temporary_workspace};
    // The generated-pipeline commands, in --workspace or a temporary folder.
    namespace app_cmd = percept::app;
    const std::vector<GeneratedCommand> generated = {
        {"align", &align_args.workspace,
         [&](std::string* e) { return app_cmd::AlignConfigYaml(align_args, e); },
         [&](const auto& r) { return app_cmd::FinishAlign(align_args, r); }},
        {"segment", &segment_args.workspace,
         [&](std::string* e) { return app_cmd::SegmentConfigYaml(segment_args, e); },
         [&](const auto& r) { return app_cmd::FinishSegment(segment_args, r); }},
        {"compare", &compare_args.workspace,
         [&](std::string* e) { return app_cmd::CompareConfigYaml(compare_args, e); },
         [&](const auto& r) { return app_cmd::FinishCompare(compare_args, r); }},
        {"detect-parts", &detect_args.workspace,
         [&](std::string* e) { return app_cmd::DetectPartsConfigYaml(detect_args, e); },
         [&](const auto& r) { return app_cmd::FinishDetectParts(detect_args, r); }},
        {"map", &map_args.workspace,
         [&](std::string* e) { return app_cmd::MapConfigYaml(map_args, e); },
         [&](const auto& r) { return app_cmd::FinishMap(map_args, r); }},
        {"recognize", &recognize_args.workspace,
         [&](std::string* e) { return app_cmd::RecognizeConfigYaml(recognize_args, e); },
         [&](const auto& r) { return app_cmd::FinishRecognize(recognize_args, r); }},
        {"landmarks", &landmarks_args.workspace,
         [&](std::string* e) { return app_cmd::LandmarksConfigYaml(landmarks_args, e); },
         [&](const auto& r) { return app_cmd::FinishLandmarks(landmarks_args, r); }},
    };
    const GeneratedCommand* command = nullptr;
    for (const GeneratedCommand& g : generated) {
      if (app.got_subcommand(g.name)) command = &g;
    }
    if (command != nullptr) {
      const char* name = command->name;
      std::string error;
      const std::string yaml = command->yaml(&error);
      if (!error.empty()) {
        std::cerr << "percept " << name << ": " << error << "\n";
        return kUsageError;
      }
      std::string ws = *command->workspace;
      if (ws.empty()) {
        std::string tmpl =
            (std::filesystem::temp_directory_path() / (std::string("percept-") + name + "-XXXXXX"))
                .string();
        if (mkdtemp(tmpl.data()) == nullptr) {
          std::cerr << "percept " << name << ": cannot create a temporary folder in "
                    << std::filesystem::temp_directory_path().string() << "\n";
          return 1;
        }
        ws = temporary_workspace = tmpl;
      }
      overrides.workspace = std::filesystem::absolute(ws).lexically_normal().string();
      // Saved beside the run, as its first line says, for `percept run`.
      const std::string saved = *overrides.workspace + "/" + name + ".yaml";
      std::error_code ec;
      std::filesystem::create_directories(*overrides.workspace, ec);
      const percept::Status written = percept::WriteFileAtomic(saved, yaml);
      if (!written.ok()) {
        std::cerr << "percept " << name << ": " << written.message() << "\n";
        return 1;
      }
      loaded = percept::pipeline::LoadConfigFromString(yaml, saved, registry, overrides);
    } else if (app.got_subcommand("reconstruct")) {
      // The generated pipeline, saved in the workspace for `percept run`.
      std::string error;
      std::string yaml;
      yaml = percept::app::ReconstructConfigYaml(rec_args, &error);
      if (!error.empty()) {
        std::cerr << "percept reconstruct: " << error << "\n";
        return kUsageError;
      }
      const std::string ws = std::filesystem::absolute(rec_args.workspace).lexically_normal().string();
      std::error_code ec;
      std::filesystem::create_directories(ws, ec);
      const std::string saved = ws + "/reconstruct.yaml";
      const percept::Status written = percept::WriteFileAtomic(saved, yaml);
      if (!written.ok()) {
        std::cerr << "percept reconstruct: " << written.message() << "\n";
        return 1;
      }
      overrides.workspace = ws;
      loaded = percept::pipeline::LoadConfigFromString(yaml, saved, registry, overrides);
    } else {
      loaded = percept::pipeline::LoadConfig(config_path, registry, overrides);
    }
    if (!loaded.ok()) return PrintErrors(loaded);
    const auto& config = *loaded.config;

    if (app.got_subcommand("validate")) {
      std::vector<std::string> ids;
      for (const auto& e : config.stages) ids.push_back(e.id);
      std::cout << config_path << ": OK (" << config.stages.size() << " stages: "
                << percept::Join(ids, ", ") << "; workspace " << config.workspace << ")\n";
      return 0;
    }

    InstallSigint();
    percept::pipeline::RunOptions options;
    options.force = force;
    options.from = from;
    options.only = only;
    const auto report = percept::pipeline::RunPipeline(config, registry, options);
    if (!report.stages.empty()) PrintSummary(report);
    PrintSfmSummary(report);
    if (!report.status.ok()) {
      std::cerr << "percept: " << (report.status.code() == percept::StatusCode::kCancelled
                                       ? "interrupted: "
                                       : "error: ")
                << report.status.message() << "\n";
      if (report.status.code() == percept::StatusCode::kCancelled) {
        std::cerr << "percept: nothing partial was kept; run the same command again to resume\n";
      }
      return percept::ExitCodeFor(report.status);
    }
    if (command != nullptr) return command->finish(report);
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "percept: internal error: " << e.what() << "\n";
    return 1;
  }
}
