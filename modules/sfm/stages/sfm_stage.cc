// sfm: images + features + matches + two-view geometries -> reconstruction
// (incremental mapper). Writes the largest model as `reconstruction`
// (model/, COLMAP binary), every model as `models` (models/0, models/1, ...)
// and unregistered.json (each image that is in no model, with the reason).
#include <algorithm>
#include <map>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "percept/core/atomic_file.h"
#include "percept/core/colmap_io.h"
#include "percept/core/progress.h"
#include "percept/features/features.h"
#include "percept/features/matching.h"
#include "percept/sfm/colors.h"
#include "percept/sfm/mapper.h"
#include "percept/stages/features.h"
#include "percept/stages/geometry.h"
#include "percept/stages/images_artifact.h"
#include "percept/stages/sfm.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

sfm::MapperOptions OptionsFrom(const json& p, const pipeline::StageContext& ctx) {
  sfm::MapperOptions o;
  o.init_min_tri_angle_deg = p["init_min_tri_angle_deg"];
  o.init_max_h_f_ratio = p["init_max_h_f_ratio"];
  o.init_min_inliers = static_cast<int>(p["init_min_inliers"].get<int64_t>());
  o.init_min_points = static_cast<int>(p["init_min_points"].get<int64_t>());
  o.abs_pose_max_error_px = p["abs_pose_max_error_px"];
  o.abs_pose_min_inliers = static_cast<int>(p["abs_pose_min_inliers"].get<int64_t>());
  o.max_reproj_error_px = p["max_reproj_error_px"];
  o.min_tri_angle_deg = p["min_tri_angle_deg"];
  o.local_ba_images = static_cast<int>(p["local_ba_images"].get<int64_t>());
  o.global_ba_growth = p["global_ba_growth"];
  o.ba_max_iterations = static_cast<int>(p["ba_max_iterations"].get<int64_t>());
  o.refine_known_intrinsics = p["refine_known_intrinsics"];
  o.multiple_models = p["multiple_models"];
  o.min_model_size = static_cast<int>(p["min_model_size"].get<int64_t>());
  o.num_threads = ctx.threads();
  o.seed = ctx.seed();
  return o;
}

// The mapper's input from the front end's artifacts.
StatusOr<sfm::MapperInput> LoadInput(pipeline::StageContext& ctx, const ImageList& list) {
  sfm::MapperInput in;
  for (const ImportedCamera& c : list.cameras) in.cameras.push_back({c.camera, c.KnownIntrinsics()});
  const std::string fdir = ctx.InputPath("features");
  PERCEPT_ASSIGN_OR_RETURN(FeatureIndex index, ReadFeatureIndex(fdir));
  for (const ImportedImage& im : list.images) {
    sfm::MapperImage mi;
    mi.id = ImageId(im.id);
    mi.camera_id = CameraId(im.camera_id);
    mi.name = im.name;
    if (const FeatureIndexEntry* e = index.Find(im.id)) {
      PERCEPT_ASSIGN_OR_RETURN(features::FeatureSet f, features::ReadFeatures(fdir + "/" + e->file));
      mi.keypoints.reserve(f.size());
      for (const auto& kp : f.keypoints) mi.keypoints.emplace_back(kp.x, kp.y);
    }
    in.images.push_back(std::move(mi));
  }
  PERCEPT_ASSIGN_OR_RETURN(std::vector<features::PairMatches> matches,
                           features::ReadMatches(ctx.InputPath("matches")));
  std::map<std::pair<uint32_t, uint32_t>, const features::PairMatches*> by_pair;
  for (const auto& pm : matches) by_pair[{pm.image1, pm.image2}] = &pm;
  PERCEPT_ASSIGN_OR_RETURN(std::vector<VerifiedPair> verified,
                           ReadTwoViewGeometries(ctx.InputPath("two_view_geometries")));
  for (const VerifiedPair& v : verified) {
    const geometry::TwoViewGeometry& g = v.geometry;
    if (g.config == geometry::TwoViewConfig::kUnverified ||
        g.config == geometry::TwoViewConfig::kDegenerate)
      continue;
    auto it = by_pair.find({v.image1, v.image2});
    const std::string name = "pair (" + std::to_string(v.image1) + ", " + std::to_string(v.image2) + ")";
    if (it == by_pair.end())
      return FailedPrecondition("two_view_geometries: " + name + " has no matches in the matches artifact");
    const features::PairMatches& pm = *it->second;
    sfm::MapperPair mp;
    mp.image1 = ImageId(v.image1);
    mp.image2 = ImageId(v.image2);
    mp.config = g.config;
    mp.F = g.F;
    mp.cam2_from_cam1 = g.cam2_from_cam1;
    mp.h_f_inlier_ratio = g.h_f_inlier_ratio;
    mp.median_tri_angle_deg = g.median_tri_angle_deg;
    mp.inliers.reserve(g.inliers.size());
    for (uint32_t m : g.inliers) {
      if (m >= pm.matches.size())
        return FailedPrecondition("two_view_geometries: " + name + " names match " + std::to_string(m) +
                                  " of " + std::to_string(pm.matches.size()));
      mp.inliers.push_back({pm.matches[m].idx1, pm.matches[m].idx2});
    }
    in.pairs.push_back(std::move(mp));
  }
  return in;
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  const sfm::MapperOptions options = OptionsFrom(p, ctx);
  PERCEPT_RETURN_IF_ERROR(options.Check());
  PERCEPT_ASSIGN_OR_RETURN(ImageList list, ReadImageList(ctx.InputPath("images")));
  PERCEPT_ASSIGN_OR_RETURN(sfm::MapperInput input, LoadInput(ctx, list));

  Progress progress("sfm", input.images.size(), "images registered");
  sfm::MapperCallbacks cb;
  cb.tick = [&ctx]() { return ctx.Tick(); };
  cb.cancelled = [&ctx]() { return ctx.Cancelled(); };
  uint64_t shown = 0;
  cb.on_register = [&](size_t registered, size_t) {
    // Progress counts over all models; a new model restarts its own count.
    if (registered > shown) progress.Add(registered - shown);
    shown = registered;
  };
  PERCEPT_ASSIGN_OR_RETURN(sfm::MapperResult result, sfm::RunMapper(input, options, cb));
  progress.Finish();

  std::map<ImageId, std::string> paths;
  for (const ImportedImage& im : list.images) paths[ImageId(im.id)] = im.path;
  const std::string out = ctx.output_dir();
  json models = json::array();
  size_t registered = 0;
  for (size_t m = 0; m < result.models.size(); ++m) {
    Reconstruction& rec = result.models[m];
    if (p["colors"]) PERCEPT_RETURN_IF_ERROR(sfm::ColorPoints(paths, &rec));
    PERCEPT_RETURN_IF_ERROR(rec.Check());
    PERCEPT_RETURN_IF_ERROR(WriteColmapModel(rec, out + "/models/" + std::to_string(m), ColmapFormat::kBinary));
    if (m == 0) PERCEPT_RETURN_IF_ERROR(WriteColmapModel(rec, out + "/model", ColmapFormat::kBinary));
    registered += rec.images().size();
    models.push_back({{"images", rec.images().size()},
                      {"points", rec.points3D().size()},
                      {"observations", rec.NumObservations()},
                      {"mean_track_length", rec.MeanTrackLength()},
                      {"mean_reprojection_error_px", rec.MeanReprojectionError()}});
  }
  json unregistered = json::array();
  for (const sfm::UnregisteredImage& u : result.unregistered) {
    unregistered.push_back({{"image_id", u.id.value()}, {"name", u.name}, {"reason", u.reason}});
    spdlog::warn("sfm: {} not registered: {}", u.name, u.reason);
  }
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(out + "/unregistered.json", unregistered.dump(1) + "\n"));
  if (result.models.empty()) {
    return FailedPrecondition("sfm: no model could be built from " + std::to_string(input.images.size()) +
                              " images (" + std::to_string(input.pairs.size()) +
                              " verified pairs); no initial pair gave at least " +
                              std::to_string(options.init_min_points) +
                              " points. Each image's reason is logged above.");
  }
  ctx.AddOutput("reconstruction", "model");
  ctx.AddOutput("models", "models");
  const Reconstruction& best = result.models[0];
  auto& mt = ctx.metrics();
  mt["images_total"] = input.images.size();
  mt["images_registered"] = registered;
  mt["models"] = models;
  mt["points"] = best.points3D().size();
  mt["mean_track_length"] = best.MeanTrackLength();
  mt["mean_reprojection_error_px"] = best.MeanReprojectionError();
  mt["unregistered"] = unregistered;
  const sfm::MapperStats& s = result.stats;
  mt["tracks"] = s.tracks;
  mt["tracks_mean_length"] = s.mean_track_length;
  mt["track_matches_skipped"] = s.skipped_track_matches;
  mt["local_ba"] = s.local_ba;
  mt["global_ba"] = s.global_ba;
  mt["ba_time_s"] = s.ba_time_s;
  mt["init_pairs_tried"] = s.init_pairs_tried;
  mt["registrations_tried"] = s.registrations_tried;
  mt["registrations_failed"] = s.registrations_failed;
  mt["points_filtered"] = s.points_filtered;
  mt["observations_filtered"] = s.observations_filtered;
  spdlog::info("sfm: {} of {} images registered in {} model(s); largest: {} images, {} points, "
               "mean track {:.2f}, mean error {:.3f} px",
               registered, input.images.size(), result.models.size(), best.images().size(),
               best.points3D().size(), best.MeanTrackLength(), best.MeanReprojectionError());
  return Status::Ok();
}

pipeline::StageDef SfmStage() {
  pipeline::StageDef def;
  def.type = "sfm";
  def.module = "sfm";
  def.version = 1;
  def.summary = "Incremental structure from motion: initial pair, PnP registration, triangulation, local/global BA";
  def.params = {
      ParamSpec::Double("init_min_tri_angle_deg", 16.0).Range(0, 89)
          .Doc("an initial pair wants this median triangulation angle"),
      ParamSpec::Double("init_max_h_f_ratio", 0.7).Range(0.01, 1)
          .Doc("an initial pair wants an H/F inlier ratio below this"),
      ParamSpec::Int("init_min_inliers", 100).Range(5, 1000000).Doc("inliers an initial pair needs"),
      ParamSpec::Int("init_min_points", 100).Range(1, 1000000)
          .Doc("points that must survive the initial pair's bundle adjustment"),
      ParamSpec::Double("abs_pose_max_error_px", 12.0).Range(0.1, 1000).Doc("PnP RANSAC threshold"),
      ParamSpec::Int("abs_pose_min_inliers", 30).Range(4, 1000000).Doc("PnP inliers to register an image"),
      ParamSpec::Double("max_reproj_error_px", 4.0).Range(0.1, 1000)
          .Doc("observations above this reprojection error are dropped"),
      ParamSpec::Double("min_tri_angle_deg", 1.5).Range(0, 89)
          .Doc("points under this triangulation angle are dropped"),
      ParamSpec::Int("local_ba_images", 6).Range(1, 1000).Doc("images in the local bundle adjustment window"),
      ParamSpec::Double("global_ba_growth", 0.1).Range(0.001, 100)
          .Doc("global bundle adjustment when the model grew by this fraction"),
      ParamSpec::Int("ba_max_iterations", 50).Range(1, 10000).Doc("iterations per bundle adjustment"),
      ParamSpec::Bool("refine_known_intrinsics", false)
          .Doc("also refine intrinsics that came from the config or EXIF"),
      ParamSpec::Bool("multiple_models", true).Doc("build further models when the view graph falls apart"),
      ParamSpec::Int("min_model_size", 3).Range(2, 1000000).Doc("smaller models are discarded"),
      ParamSpec::Bool("colors", true).Doc("colour the points from the images"),
  };
  def.inputs = {{"images", true, "cameras and image files"},
                {"features", true, "keypoints"},
                {"matches", true, "the match lists the inliers index"},
                {"two_view_geometries", true, "verified pairs"}};
  def.outputs = {{"reconstruction", "model/: the largest model (COLMAP binary)"},
                 {"models", "models/N/: every model, largest first; unregistered.json"}};
  def.run = Run;
  return def;
}

}  // namespace

Status RegisterSfmStages(pipeline::StageRegistry& registry) { return registry.Register(SfmStage()); }

}  // namespace percept::stages
