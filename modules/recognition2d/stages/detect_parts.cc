// detect_parts_2d: images + a part model -> detections.json (boxes, part
// placements, scores per image) and, with `visualize`, one PNG per image with
// the root box, the part boxes and the springs (parent centre to part centre).
// With a reconstruction, the best detection of every registered image is
// lifted into 3D: the centres of its root and parts, seen in several views,
// are triangulated (`parts_3d` in detections.json).
#include <cmath>
#include <filesystem>
#include <limits>
#include <optional>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "percept/core/atomic_file.h"
#include "percept/core/colmap_io.h"
#include "percept/core/progress.h"
#include "percept/geometry/triangulation.h"
#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/part_model.h"
#include "percept/recognition2d/sample.h"
#include "percept/stages/images_artifact.h"
#include "recognition2d_stages_internal.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;
using recognition2d::Box;
using recognition2d::Detection;

json BoxJson(const Box& b) { return {b.x1, b.y1, b.x2, b.y2}; }

Eigen::Vector2d Centre(const Box& b) { return {0.5 * (b.x1 + b.x2), 0.5 * (b.y1 + b.y2)}; }

// The best detection of one registered view.
struct LiftView {
  const Camera* camera = nullptr;
  Rigid3 cam_from_world;
  const Detection* detection = nullptr;
};

// Per component seen in two or more views: the root's and every part's box
// centres triangulated robustly. Boxes and cameras share COLMAP's pixel
// convention (the top-left pixel's centre is (0.5, 0.5)).
json LiftToThreeD(const recognition2d::PartModel& model, const std::vector<LiftView>& views, double max_error_px,
                  uint64_t seed, size_t* lifted) {
  json out = json::array();
  for (size_t c = 0; c < model.components.size(); ++c) {
    std::vector<const LiftView*> seen;
    for (const LiftView& v : views)
      if (v.detection->component == static_cast<int>(c)) seen.push_back(&v);
    if (seen.size() < 2) continue;
    const recognition2d::Component& comp = model.components[c];
    for (int k = -1; k < static_cast<int>(comp.parts.size()); ++k) {
      std::vector<const Camera*> cameras;
      std::vector<Rigid3> poses;
      std::vector<Eigen::Vector2d> pixels;
      for (const LiftView* v : seen) {
        const Box& b = k < 0 ? v->detection->box : v->detection->parts[static_cast<size_t>(k)].box;
        cameras.push_back(v->camera);
        poses.push_back(v->cam_from_world);
        pixels.push_back(Centre(b));
      }
      geometry::TriangulationOptions topt;
      topt.max_error_px = max_error_px;
      topt.seed = seed;
      const geometry::TriangulationResult t = geometry::TriangulateTrack(cameras, poses, pixels, topt);
      if (!t.success) continue;
      ++*lifted;
      out.push_back({{"component", c},
                     {"part", k < 0 ? std::string("root") : comp.parts[static_cast<size_t>(k)].name},
                     {"xyz", {t.point.x(), t.point.y(), t.point.z()}},
                     {"views", seen.size()},
                     {"inliers", std::count(t.inlier_mask.begin(), t.inlier_mask.end(), true)},
                     {"max_angle_deg", t.max_angle_deg}});
    }
  }
  return out;
}

// Detections (or sampled hypotheses) as JSON: box, score, component, parts.
json DetectionsJson(const recognition2d::PartModel& model, const std::vector<Detection>& dets) {
  json jd = json::array();
  for (const Detection& d : dets) {
    json parts = json::array();
    const recognition2d::Component& comp = model.components[static_cast<size_t>(d.component)];
    for (size_t i = 0; i < d.parts.size(); ++i) {
      parts.push_back({{"name", comp.parts[i].name},
                       {"parent", comp.parts[i].parent},
                       {"box", BoxJson(d.parts[i].box)},
                       {"score", d.parts[i].score}});
    }
    jd.push_back({{"box", BoxJson(d.box)},
                  {"score", d.score},
                  {"component", d.component},
                  {"parts", std::move(parts)}});
  }
  return jd;
}

// The image with detections drawn, written atomically as PNG.
Status WriteVisualization(const std::string& image_path, const std::string& out_path,
                          const recognition2d::PartModel& model,
                          const std::vector<Detection>& dets) {
  cv::Mat im = cv::imread(image_path, cv::IMREAD_COLOR);
  if (im.empty()) return IoError(image_path + ": cannot decode the image for drawing");
  auto pt = [](double x, double y) {
    return cv::Point(static_cast<int>(std::lround(x)), static_cast<int>(std::lround(y)));
  };
  auto centre = [&](const Box& b) { return pt(0.5 * (b.x1 + b.x2), 0.5 * (b.y1 + b.y2)); };
  const int thick = std::max(1, static_cast<int>(std::lround(std::max(im.cols, im.rows) / 400.0)));
  for (size_t k = dets.size(); k-- > 0;) {  // best drawn last, on top
    const Detection& d = dets[k];
    const recognition2d::Component& comp = model.components[static_cast<size_t>(d.component)];
    for (size_t i = 0; i < d.parts.size(); ++i) {
      const int parent = comp.parts[i].parent;
      const Box& from = parent < 0 ? d.box : d.parts[static_cast<size_t>(parent)].box;
      cv::line(im, centre(from), centre(d.parts[i].box), cv::Scalar(0, 220, 255), thick);
      cv::rectangle(im, pt(d.parts[i].box.x1, d.parts[i].box.y1),
                    pt(d.parts[i].box.x2, d.parts[i].box.y2), cv::Scalar(255, 120, 0), thick);
    }
    cv::rectangle(im, pt(d.box.x1, d.box.y1), pt(d.box.x2, d.box.y2), cv::Scalar(0, 200, 0),
                  thick + 1);
    char label[32];
    std::snprintf(label, sizeof label, "%.2f", d.score);
    cv::putText(im, label, pt(d.box.x1 + 2, d.box.y1 + 14 * thick), cv::FONT_HERSHEY_SIMPLEX,
                0.45 * thick, cv::Scalar(0, 200, 0), thick);
  }
  return WritePng(out_path, im);
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(ImageList list, ReadImageList(ctx.InputPath("images")));
  std::optional<Reconstruction> reconstruction;
  if (ctx.Input("reconstruction") != nullptr) {
    PERCEPT_ASSIGN_OR_RETURN(Reconstruction r,
                             ReadColmapModel(ctx.InputPath("reconstruction"), ColmapFormat::kBinary));
    reconstruction = std::move(r);
  }
  // Kept for the lifting: every image's detections, and its registered view.
  std::vector<std::vector<Detection>> kept;
  std::vector<LiftView> lift_views;
  const std::string model_path = p["model"];
  PERCEPT_ASSIGN_OR_RETURN(recognition2d::PartModel model,
                           recognition2d::ReadAnyPartModel(model_path));
  recognition2d::DetectOptions opt;
  if (p.contains("threshold") && !p["threshold"].is_null()) {
    opt.use_model_threshold = false;
    opt.threshold = p["threshold"];
  }
  opt.nms_overlap = p["nms_overlap"];
  opt.nms_over_union = p["nms"] == "union";
  opt.max_detections = static_cast<int>(p["max_detections"]);
  opt.box_prediction = p["box_prediction"];
  opt.threads = ctx.threads();
  const bool visualize = p["visualize"];
  const int sample_count = static_cast<int>(p["sample_hypotheses"]);
  const std::string vis_dir = ctx.output_dir() + "/visualize";
  PERCEPT_RETURN_IF_ERROR(MakeDirs(vis_dir));
  // The smallest image the model can see: its largest root filter, plus the
  // cells HOG drops, at the finest root scale.
  const Eigen::Vector2i root = model.MaxRootSize();
  const int min_w = (root.x() + 2) * model.sbin, min_h = (root.y() + 2) * model.sbin;
  const int min_side = 5 * model.sbin;  // the pyramid's coarsest level (PyramidOptions::min_cells)

  json images = json::array();
  size_t total = 0, too_small = 0;
  double best_score = -std::numeric_limits<double>::infinity();
  Progress progress("detect_parts_2d", list.images.size(), "images");
  for (const ImportedImage& info : list.images) {
    PERCEPT_RETURN_IF_ERROR(ctx.Tick());
    PERCEPT_ASSIGN_OR_RETURN(recognition2d::Image image, recognition2d::ReadImage(info.path));
    json ji = {{"name", info.name}, {"width", image.width}, {"height", image.height}};
    std::vector<Detection> dets;
    if (std::min(image.width, image.height) < min_side || image.width < min_w ||
        image.height < min_h) {
      ++too_small;
      ji["note"] = "smaller than the model: it needs at least " + std::to_string(min_w) + "x" +
                   std::to_string(min_h) + " pixels";
      spdlog::warn("detect_parts_2d: {} ({}x{}) is smaller than the model ({}x{} px): no detections",
                   info.name, image.width, image.height, min_w, min_h);
    } else {
      if (sample_count > 0) {
        // One pyramid for the detections and the hypotheses.
        const recognition2d::FeaturePyramid pyramid =
            recognition2d::BuildPyramidFor(model, image, ctx.threads());
        dets = recognition2d::DetectParts(model, pyramid, opt);
        recognition2d::SampleOptions so;
        so.samples = sample_count;
        so.beta = p["sample_beta"];
        so.seed = ctx.seed();
        PERCEPT_ASSIGN_OR_RETURN(std::vector<Detection> hyp,
                                 recognition2d::SamplePosterior(model, pyramid, so));
        ji["hypotheses"] = DetectionsJson(model, hyp);
      } else {
        dets = recognition2d::DetectParts(model, image, opt);
      }
    }
    ji["detections"] = DetectionsJson(model, dets);
    for (const Detection& d : dets) best_score = std::max(best_score, d.score);
    if (reconstruction && !dets.empty()) {
      const Image* registered = reconstruction->FindImageByName(info.name);
      const Camera* camera = registered ? reconstruction->cameras().Find(registered->camera_id) : nullptr;
      if (camera != nullptr) {
        kept.push_back(dets);
        lift_views.push_back({camera, registered->cam_from_world, nullptr});
      }
    }
    total += dets.size();
    images.push_back(std::move(ji));
    if (visualize) {
      PERCEPT_RETURN_IF_ERROR(
          WriteVisualization(info.path, vis_dir + "/" + FlatStem(info.name) + ".png", model, dets));
    }
    progress.Add();
  }
  progress.Finish();
  json out = {{"format", "percept-detections"},
              {"version", 1},
              {"model", model_path},
              {"class", model.name},
              {"threshold", opt.use_model_threshold ? model.threshold : opt.threshold},
              {"box_convention", "[x1, y1, x2, y2] in pixels, x2 and y2 exclusive, origin at the "
                                 "top-left corner of the top-left pixel"},
              {"images", std::move(images)}};
  size_t lifted = 0;
  if (reconstruction) {
    for (size_t i = 0; i < lift_views.size(); ++i) lift_views[i].detection = &kept[i].front();
    out["parts_3d"] = LiftToThreeD(model, lift_views, p["lift_max_error_px"], ctx.seed(), &lifted);
    out["parts_3d_convention"] = "world coordinates of the reconstruction; each from the best detection of "
                                 "every registered image, triangulated robustly (inliers within lift_max_error_px)";
    spdlog::info("detect_parts_2d: {} of the model's root and parts lifted into 3D from {} registered views",
                 lifted, lift_views.size());
  }
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/detections.json", out.dump(2) + "\n"));
  ctx.AddOutput("detections", "detections.json");
  ctx.AddOutput("visualization", "visualize");
  ctx.metrics() = {{"images", list.images.size()},
                   {"detections", total},
                   {"too_small", too_small}};
  if (total > 0) ctx.metrics()["best_score"] = best_score;
  if (reconstruction) ctx.metrics()["parts_3d"] = lifted;
  spdlog::info("detect_parts_2d: {} detections in {} images ({} too small for the model)", total,
               list.images.size(), too_small);
  return Status::Ok();
}

}  // namespace

pipeline::StageDef DetectParts2dStage() {
  pipeline::StageDef def;
  def.type = "detect_parts_2d";
  def.module = "recognition2d";
  def.version = 3;
  def.summary = "Detects objects as parts on springs (deformable part models) in the images";
  def.params = {
      ParamSpec::Path("model", pipeline::PathKind::kExistingFile)
          .Required()
          .Doc("part model: percept's JSON (train-parts) or OpenCV's dpm XML (e.g. inriaperson.xml)"),
      ParamSpec::Double("threshold", 0)
          .Optional()
          .Doc("keep detections scoring above this; unset: the model's own threshold"),
      ParamSpec::Double("nms_overlap", 0.5)
          .Range(0, 1)
          .Doc("non-maximum suppression: drop a detection whose box lies more than this share "
               "inside a better one (1 = keep all)"),
      ParamSpec::Enum("nms", "first", {"first", "union"})
          .Doc("the overlap nms_overlap measures: the intersection over the weaker box's area "
               "(voc-release), or over the union of the two (IoU; 0.3 suits faces, whose larger "
               "boxes around a found face the first keeps)"),
      ParamSpec::Int("max_detections", 0).Min(0).Doc("per image, best first; 0 = all"),
      ParamSpec::Bool("box_prediction", false)
          .Doc("report the box a component's box regression predicts from its filters' places "
               "(voc-release5's bboxpred, kept by scripts/voc_model_to_percept.py) instead of the "
               "root's; models without one are unaffected"),
      ParamSpec::Double("lift_max_error_px", 8.0)
          .Range(0.1, 1000)
          .Doc("with a reconstruction: a view's part centre is an inlier of the 3D point within "
               "this reprojection error (pixels)"),
      ParamSpec::Bool("visualize", false)
          .Doc("also write visualize/NAME.png: boxes (green), parts (blue), springs (yellow)"),
      ParamSpec::Int("sample_hypotheses", 0)
          .Range(0, 10000)
          .Doc("also draw this many hypotheses per image from the posterior (star models; "
               "`hypotheses` in detections.json, score = log marginal, boxes not clipped to the image); "
               "0 = none"),
      ParamSpec::Double("sample_beta", 1.0)
          .Range(1e-6, 1e6)
          .Doc("inverse temperature of the sampled posterior: larger = closer to the best detection"),
  };
  def.inputs = {{"images", true, "the images to search"},
                {"reconstruction", false, "lift the best detection of the registered images into 3D"}};
  def.outputs = {{"detections", "detections.json: per image, boxes, scores and part boxes"},
                 {"visualization", "visualize/: the drawn PNGs (empty unless visualize: true)"}};
  def.run = Run;
  return def;
}


}  // namespace percept::stages
