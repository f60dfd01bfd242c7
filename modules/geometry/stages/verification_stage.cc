// verification: matches -> two-view geometries (E, F or H by our RANSAC),
// choosing calibrated / uncalibrated / planar / panoramic / degenerate per
// pair, in parallel over pairs.
#include <algorithm>
#include <map>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "percept/core/atomic_file.h"
#include "percept/core/parallel.h"
#include "percept/core/progress.h"
#include "percept/features/features.h"
#include "percept/features/matching.h"
#include "percept/stages/features.h"
#include "percept/stages/geometry.h"
#include "percept/stages/images_artifact.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(ImageList list, ReadImageList(ctx.InputPath("images")));
  const std::string fdir = ctx.InputPath("features");
  PERCEPT_ASSIGN_OR_RETURN(FeatureIndex index, ReadFeatureIndex(fdir));
  PERCEPT_ASSIGN_OR_RETURN(std::vector<features::PairMatches> pairs,
                           features::ReadMatches(ctx.InputPath("matches")));

  geometry::TwoViewOptions options;
  options.min_inliers = static_cast<int>(p["min_inliers"].get<int64_t>());
  options.max_error_px = p["max_error_px"];
  options.confidence = p["confidence"];
  options.max_iterations = static_cast<int>(p["max_iterations"].get<int64_t>());
  options.max_h_inlier_ratio = p["max_h_inlier_ratio"];
  options.seed = ctx.seed();
  PERCEPT_RETURN_IF_ERROR(options.Check());
  const std::string intrinsics = p["intrinsics"];

  // Keypoints of every image in a pair (descriptors are not needed).
  std::map<uint32_t, std::vector<Eigen::Vector2d>> keypoints;
  for (const auto& pm : pairs) {
    for (uint32_t id : {pm.image1, pm.image2}) {
      if (keypoints.count(id)) continue;
      const FeatureIndexEntry* e = index.Find(id);
      if (e == nullptr) return FailedPrecondition("matches name image " + std::to_string(id) + ", which has no features");
      PERCEPT_ASSIGN_OR_RETURN(features::FeatureSet f, features::ReadFeatures(fdir + "/" + e->file));
      auto& pts = keypoints[id];
      pts.reserve(f.size());
      for (const auto& kp : f.keypoints) pts.emplace_back(kp.x, kp.y);
    }
  }
  // A camera counts as calibrated when its focal length came from the config
  // or EXIF (or always / never, as the `intrinsics` option says).
  std::map<uint32_t, const Camera*> camera_by_image;
  for (const ImportedImage& im : list.images) {
    const ImportedCamera* c = list.FindCamera(im.camera_id);
    const bool use = c != nullptr && intrinsics != "ignore" &&
                     (intrinsics != "auto" || c->KnownIntrinsics());
    camera_by_image[im.id] = use ? &c->camera : nullptr;
  }
  auto camera_of = [&](uint32_t image_id) -> const Camera* {
    auto it = camera_by_image.find(image_id);
    return it == camera_by_image.end() ? nullptr : it->second;
  };

  std::vector<VerifiedPair> results(pairs.size());
  Progress progress("verification", pairs.size(), "pairs");
  PERCEPT_RETURN_IF_ERROR(ParallelFor(pairs.size(), ResolveThreads(ctx.threads(), pairs.size()),
                                      [&](size_t k, int) -> Status {
    PERCEPT_RETURN_IF_ERROR(ctx.Tick());
    const features::PairMatches& pm = pairs[k];
    const auto& k1 = keypoints.at(pm.image1);
    const auto& k2 = keypoints.at(pm.image2);
    geometry::Points2D x1, x2;
    x1.reserve(pm.matches.size());
    x2.reserve(pm.matches.size());
    for (const auto& m : pm.matches) {
      if (m.idx1 >= k1.size() || m.idx2 >= k2.size()) {
        return FailedPrecondition("matches of pair (" + std::to_string(pm.image1) + ", " +
                                  std::to_string(pm.image2) + ") name a keypoint past the image's features");
      }
      x1.push_back(k1[m.idx1]);
      x2.push_back(k2[m.idx2]);
    }
    geometry::TwoViewOptions o = options;
    o.seed = options.seed + k;  // independent, reproducible streams per pair
    VerifiedPair& out = results[k];
    out.image1 = pm.image1;
    out.image2 = pm.image2;
    out.num_matches = static_cast<uint32_t>(pm.matches.size());
    out.geometry = geometry::EstimateTwoViewGeometry(x1, x2, camera_of(pm.image1), camera_of(pm.image2), o);
    progress.Add();
    return Status::Ok();
  }));
  progress.Finish();

  PERCEPT_RETURN_IF_ERROR(WriteTwoViewGeometries(results, ctx.output_dir() + "/two_view_geometries.bin"));
  json summary = json::array();
  std::map<std::string, size_t> by_config;
  std::vector<size_t> inliers;
  for (const VerifiedPair& v : results) {
    const auto& g = v.geometry;
    const std::string config = geometry::TwoViewConfigName(g.config);
    by_config[config]++;
    const bool verified = g.config != geometry::TwoViewConfig::kUnverified &&
                          g.config != geometry::TwoViewConfig::kDegenerate;
    if (verified) inliers.push_back(g.inliers.size());
    json s = {{"image1", v.image1},         {"image2", v.image2},
              {"config", config},           {"matches", v.num_matches},
              {"inliers", g.inliers.size()}, {"h_f_inlier_ratio", g.h_f_inlier_ratio},
              {"median_tri_angle_deg", g.median_tri_angle_deg}};
    if (!g.reason.empty()) s["reason"] = g.reason;
    summary.push_back(s);
  }
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/pairs.json", summary.dump(1) + "\n"));
  ctx.AddOutput("two_view_geometries", "two_view_geometries.bin");
  std::sort(inliers.begin(), inliers.end());
  auto& m = ctx.metrics();
  m["pairs_tried"] = results.size();
  m["pairs_verified"] = inliers.size();
  m["inliers_median"] = inliers.empty() ? 0 : inliers[inliers.size() / 2];
  m["configs"] = by_config;
  m["pairs"] = summary;
  spdlog::info("verification: {}/{} pairs verified, median {} inliers", inliers.size(), results.size(),
               inliers.empty() ? 0 : inliers[inliers.size() / 2]);
  return Status::Ok();
}

}  // namespace

pipeline::StageDef VerificationStage() {
  pipeline::StageDef def;
  def.type = "verification";
  def.module = "geometry";
  def.version = 1;
  def.summary = "Verifies matches with E, F or H estimated by RANSAC and classifies each pair";
  def.params = {
      ParamSpec::Int("min_inliers", 15).Range(5, 1000000).Doc("fewer inliers leave the pair unverified"),
      ParamSpec::Double("max_error_px", 4.0).Range(0.01, 1000).Doc("RANSAC inlier threshold in pixels"),
      ParamSpec::Double("confidence", 0.999).Range(0.5, 1.0).Doc("RANSAC confidence for the adaptive stop"),
      ParamSpec::Int("max_iterations", 10000).Range(1, 10000000).Doc("RANSAC iteration cap"),
      ParamSpec::Double("max_h_inlier_ratio", 0.8).Range(0, 1)
          .Doc("above this H/F (H/E) inlier ratio a pair is planar or panoramic"),
      ParamSpec::Enum("intrinsics", "auto", {"auto", "always", "ignore"})
          .Doc("estimate E with the cameras' intrinsics: auto = when from config or EXIF"),
  };
  def.inputs = {{"images", true, "cameras"},
                {"features", true, "keypoints"},
                {"matches", true, "putative matches"}};
  def.outputs = {{"two_view_geometries", "two_view_geometries.bin and pairs.json"}};
  def.run = Run;
  return def;
}

Status RegisterGeometryStages(pipeline::StageRegistry& registry) {
  return registry.Register(VerificationStage());
}

}  // namespace percept::stages
