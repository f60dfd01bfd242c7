// features: images -> one compact binary feature file per image, extracted in
// parallel with the number of concurrent extractions bounded by memory.
#include <sys/sysinfo.h>

#include <algorithm>
#include <mutex>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "percept/core/atomic_file.h"
#include "percept/core/parallel.h"
#include "percept/core/progress.h"
#include "percept/features/features.h"
#include "percept/stages/features.h"
#include "percept/stages/images_artifact.h"
#include "stages_internal.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

size_t PhysicalMemoryBytes() {
  struct sysinfo info {};
  if (sysinfo(&info) != 0) return size_t{4} << 30;
  return static_cast<size_t>(info.totalram) * info.mem_unit;
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(ImageList list, ReadImageList(ctx.InputPath("images")));
  features::FeatureOptions options;
  PERCEPT_ASSIGN_OR_RETURN(options.type, features::FeatureTypeFromName(p["type"]));
  options.max_features = p["max_features"];
  options.max_orientations = static_cast<int>(p["max_orientations"].get<int64_t>());
  options.max_image_size = p["max_image_size"];
  PERCEPT_ASSIGN_OR_RETURN(options.selection, features::FeatureSelectionFromName(p["selection"]));
  options.sift_octaves = static_cast<int>(p["sift_octaves"].get<int64_t>());
  PERCEPT_RETURN_IF_ERROR(options.Check());

  // Bound parallelism by memory: the largest image's estimated peak times the
  // number of workers stays below the budget.
  const int64_t budget_mb = p["max_memory_mb"];
  const size_t budget =
      budget_mb > 0 ? static_cast<size_t>(budget_mb) << 20 : PhysicalMemoryBytes() / 2;
  size_t per_image = 1;
  for (const ImportedImage& im : list.images) {
    per_image = std::max(per_image, features::EstimateExtractionMemory(im.width, im.height, options));
  }
  int threads = ResolveThreads(ctx.threads(), list.images.size());
  const int by_memory = static_cast<int>(std::max<size_t>(1, budget / per_image));
  if (by_memory < threads) {
    spdlog::info("features: {} parallel extractions fit in the {} MB memory budget (about {} MB each)",
                 by_memory, budget >> 20, per_image >> 20);
    threads = by_memory;
  }

  const std::string dir = ctx.output_dir() + "/features";
  PERCEPT_RETURN_IF_ERROR(MakeDirs(dir));
  std::vector<size_t> counts(list.images.size(), 0);
  std::vector<std::string> errors(list.images.size());
  Progress progress("features", list.images.size(), "images");
  Status s = ParallelFor(list.images.size(), threads, [&](size_t i, int) -> Status {
    PERCEPT_RETURN_IF_ERROR(ctx.Tick());
    const ImportedImage& im = list.images[i];
    auto f = features::ExtractFeatures(im.path, options);
    if (!f.ok()) {
      errors[i] = f.status().message();
      spdlog::warn("features: skipping {}", errors[i]);
    } else {
      if (f->image_width != im.width || f->image_height != im.height) {
        errors[i] = im.path + ": decoded as " + std::to_string(f->image_width) + "x" +
                    std::to_string(f->image_height) + " but its header says " +
                    std::to_string(im.width) + "x" + std::to_string(im.height);
        spdlog::warn("features: skipping {}", errors[i]);
      } else {
        if (f->size() == 0) spdlog::warn("features: no features in {} (blank or textureless?)", im.path);
        counts[i] = f->size();
        PERCEPT_RETURN_IF_ERROR(
            features::WriteFeatures(*f, dir + "/" + std::to_string(im.id) + ".pfeat"));
      }
    }
    progress.Add();
    return Status::Ok();
  });
  PERCEPT_RETURN_IF_ERROR(s);
  progress.Finish();

  json index = {{"format", "percept-features"}, {"version", 1}, {"type", p["type"]}};
  index["images"] = json::array();
  index["failed"] = json::array();
  std::vector<size_t> ok_counts;
  for (size_t i = 0; i < list.images.size(); ++i) {
    const uint32_t id = list.images[i].id;
    if (!errors[i].empty()) {
      index["failed"].push_back({{"image_id", id}, {"reason", errors[i]}});
      continue;
    }
    index["images"].push_back(
        {{"image_id", id}, {"file", std::to_string(id) + ".pfeat"}, {"keypoints", counts[i]}});
    ok_counts.push_back(counts[i]);
  }
  if (ok_counts.empty()) {
    return FailedPrecondition("features: no image could be read (first: " + errors[0] + ")");
  }
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(dir + "/index.json", index.dump(1) + "\n"));
  ctx.AddOutput("features", "features");
  std::sort(ok_counts.begin(), ok_counts.end());
  size_t total = 0;
  for (size_t c : ok_counts) total += c;
  auto& m = ctx.metrics();
  m["images"] = ok_counts.size();
  m["failed"] = list.images.size() - ok_counts.size();
  m["keypoints_total"] = total;
  m["keypoints_median"] = ok_counts[ok_counts.size() / 2];
  m["parallel_extractions"] = threads;
  spdlog::info("features: {} images, median {} keypoints", ok_counts.size(), ok_counts[ok_counts.size() / 2]);
  return Status::Ok();
}

}  // namespace

pipeline::StageDef FeaturesStage() {
  pipeline::StageDef def;
  def.type = "features";
  def.module = "features";
  // 2: keypoint selection by scale; 3: sift_octaves; 4: max_features counts
  // locations (max_orientations), selection "scale" without a grid
  def.version = 4;
  def.summary = "Detects and describes keypoints in every image (SIFT, RootSIFT, ORB, AKAZE)";
  def.params = {
      ParamSpec::Enum("type", "sift", {"sift", "rootsift", "orb", "akaze"}).Doc("detector and descriptor"),
      ParamSpec::Int("max_features", 8192).Range(1, 1000000)
          .Doc("keypoint locations to keep per image, largest scale first (the default selection "
               "rounds up to whole scale levels, as COLMAP does); as in COLMAP, a SIFT location gives one "
               "feature per dominant orientation, up to max_orientations"),
      ParamSpec::Int("max_orientations", 2).Range(1, 8)
          .Doc("SIFT: features per keypoint location at most, one per dominant orientation "
               "(COLMAP's max_num_orientations)"),
      ParamSpec::Enum("selection", "scale_levels",
                      {"scale_levels", "scale", "scale_spread", "response_spread"})
          .Doc("which to keep: SIFT: whole DoG levels, coarsest first, until more than max_features "
               "locations (default; COLMAP's rule, so usually more than max_features; ORB and AKAZE: as "
               "scale_spread); largest scale first; largest scale first over a grid; or strongest "
               "response first over a grid"),
      ParamSpec::Int("sift_octaves", 0).Range(0, 30)
          .Doc("SIFT: keep the first N octaves from the upsampled one (COLMAP runs 4); 0 = all. "
               "Fewer: better localised keypoints, fewer matches"),
      ParamSpec::Int("max_image_size", 3200).Range(16, 100000)
          .Doc("detect on a copy downscaled to this longest side; keypoints stay in original pixels"),
      ParamSpec::Int("max_memory_mb", 0).Min(0)
          .Doc("bound on the memory of parallel extractions; 0 = half the physical memory"),
  };
  def.inputs = {{"images", true, "the images to describe"}};
  def.outputs = {{"features", "features/: IMAGE_ID.pfeat per image and index.json"}};
  def.run = Run;
  return def;
}

}  // namespace percept::stages
