// detect_parts_2d: images + a part model -> detections.json (boxes, part
// placements, scores per image) and, with `visualize`, one PNG per image with
// the root box, the part boxes and the springs (parent centre to part centre).
// With a reconstruction, the detections of the registered images are grouped
// into objects across views and lifted into 3D: the centres of each object's
// root and parts are triangulated (`parts_3d` in detections.json).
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

// The detections of one registered view.
struct LiftView {
  const Camera* camera = nullptr;
  Rigid3 cam_from_world;
  const std::vector<Detection>* detections = nullptr;
};

// The root's centre (k = -1) or part k's.
Eigen::Vector2d PointOf(const Detection& d, int k) {
  return Centre(k < 0 ? d.box : d.parts[static_cast<size_t>(k)].box);
}

// Points (root and parts) of two detections of one component that
// triangulate with both views as inliers.
int PairSupport(const LiftView& va, const Detection& a, const LiftView& vb, const Detection& b,
                const geometry::TriangulationOptions& topt) {
  int support = 0;
  for (int k = -1; k < static_cast<int>(a.parts.size()); ++k) {
    const geometry::TriangulationResult t = geometry::TriangulateTrack(
        {va.camera, vb.camera}, {va.cam_from_world, vb.cam_from_world}, {PointOf(a, k), PointOf(b, k)}, topt);
    if (t.success && t.inlier_mask[0] && t.inlier_mask[1]) ++support;
  }
  return support;
}

// Every object seen in two or more views: the detections are grouped
// greedily, best score first; a detection not yet taken seeds an object, and
// every other view adds its untaken detection of the same component that
// agrees with the seed on most points (root and part centres that
// triangulate within max_error_px in both views; at least half of them, and
// two). A member takes with it the detections of its view that mostly lie on
// it. Each object's root and part centres are then triangulated robustly
// over its views. Boxes and cameras share COLMAP's pixel convention (the
// top-left pixel's centre is (0.5, 0.5)).
json LiftToThreeD(const recognition2d::PartModel& model, const std::vector<LiftView>& views, double max_error_px,
                  uint64_t seed, size_t* lifted, size_t* objects) {
  geometry::TriangulationOptions topt;
  topt.max_error_px = max_error_px;
  topt.seed = seed;
  struct Ref {
    size_t view, det;
  };
  std::vector<Ref> order;
  std::vector<std::vector<char>> taken(views.size());
  for (size_t v = 0; v < views.size(); ++v) {
    taken[v].assign(views[v].detections->size(), 0);
    for (size_t d = 0; d < views[v].detections->size(); ++d) order.push_back({v, d});
  }
  auto det = [&](const Ref& r) -> const Detection& { return (*views[r.view].detections)[r.det]; };
  std::stable_sort(order.begin(), order.end(), [&](const Ref& x, const Ref& y) { return det(x).score > det(y).score; });
  json out = json::array();
  for (const Ref& s : order) {
    if (taken[s.view][s.det]) continue;
    const Detection& seed_det = det(s);
    const int points = static_cast<int>(seed_det.parts.size()) + 1;
    const int need = std::max(2, (points + 1) / 2);
    std::vector<Ref> members = {s};
    for (size_t v = 0; v < views.size(); ++v) {
      if (v == s.view) continue;
      int best_support = 0;
      size_t best = 0;
      for (size_t d = 0; d < views[v].detections->size(); ++d) {
        const Detection& cand = (*views[v].detections)[d];
        if (taken[v][d] || cand.component != seed_det.component) continue;
        const int support = PairSupport(views[s.view], seed_det, views[v], cand, topt);
        if (support > best_support) {  // ties: the better score, met first
          best_support = support;
          best = d;
        }
      }
      if (best_support >= need) members.push_back({v, best});
    }
    if (members.size() < 2) continue;
    // Taken with each member: the other detections of its view that mostly
    // lie on it (larger or shifted boxes around the same object), so that
    // they cannot make a second copy of the object.
    for (const Ref& m : members) {
      const Box& a = det(m).box;
      for (size_t d = 0; d < views[m.view].detections->size(); ++d) {
        const Box& b = (*views[m.view].detections)[d].box;
        // Over the smaller of the two boxes.
        const double overlap = std::max(recognition2d::OverlapOverFirst(a, b), recognition2d::OverlapOverFirst(b, a));
        if (d == m.det || overlap > 0.5) taken[m.view][d] = 1;
      }
    }
    const recognition2d::Component& comp = model.components[static_cast<size_t>(seed_det.component)];
    bool any = false;
    for (int k = -1; k < static_cast<int>(comp.parts.size()); ++k) {
      std::vector<const Camera*> cameras;
      std::vector<Rigid3> poses;
      std::vector<Eigen::Vector2d> pixels;
      for (const Ref& m : members) {
        cameras.push_back(views[m.view].camera);
        poses.push_back(views[m.view].cam_from_world);
        pixels.push_back(PointOf(det(m), k));
      }
      const geometry::TriangulationResult t = geometry::TriangulateTrack(cameras, poses, pixels, topt);
      if (!t.success) continue;
      ++*lifted;
      any = true;
      out.push_back({{"object", *objects},
                     {"component", seed_det.component},
                     {"part", k < 0 ? std::string("root") : comp.parts[static_cast<size_t>(k)].name},
                     {"xyz", {t.point.x(), t.point.y(), t.point.z()}},
                     {"views", members.size()},
                     {"inliers", std::count(t.inlier_mask.begin(), t.inlier_mask.end(), true)},
                     {"max_angle_deg", t.max_angle_deg}});
    }
    if (any) ++*objects;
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
  // Kept for the lifting: the detections of every registered image, and its view.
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
  size_t lifted = 0, objects = 0;
  if (reconstruction) {
    for (size_t i = 0; i < lift_views.size(); ++i) lift_views[i].detections = &kept[i];
    out["parts_3d"] = LiftToThreeD(model, lift_views, p["lift_max_error_px"], ctx.seed(), &lifted, &objects);
    out["parts_3d_convention"] =
        "world coordinates of the reconstruction; per object (detections of one component grouped across the "
        "registered images, at most one per image, by the agreement of their root and part centres), each "
        "centre triangulated robustly (inliers within lift_max_error_px)";
    spdlog::info("detect_parts_2d: {} objects lifted into 3D ({} root and part centres) from {} registered views",
                 objects, lifted, lift_views.size());
  }
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/detections.json", out.dump(2) + "\n"));
  ctx.AddOutput("detections", "detections.json");
  ctx.AddOutput("visualization", "visualize");
  ctx.metrics() = {{"images", list.images.size()},
                   {"detections", total},
                   {"too_small", too_small}};
  if (total > 0) ctx.metrics()["best_score"] = best_score;
  if (reconstruction) {
    ctx.metrics()["parts_3d"] = lifted;
    ctx.metrics()["objects_3d"] = objects;
  }
  spdlog::info("detect_parts_2d: {} detections in {} images ({} too small for the model)", total,
               list.images.size(), too_small);
  return Status::Ok();
}

}  // namespace

pipeline::StageDef DetectParts2dStage() {
  pipeline::StageDef def;
  def.type = "detect_parts_2d";
  def.module = "recognition2d";
  def.version = 4;  // 4: every object lifted into 3D, not only the best detection per image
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
          .Doc("with a reconstruction: two views' detections belong to one object when most of "
               "their root and part centres triangulate within this reprojection error (pixels), "
               "and a view's centre is an inlier of the object's 3D point within it"),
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
                {"reconstruction", false, "lift every object seen in two or more registered images into 3D"}};
  def.outputs = {{"detections", "detections.json: per image, boxes, scores and part boxes"},
                 {"visualization", "visualize/: the drawn PNGs (empty unless visualize: true)"}};
  def.run = Run;
  return def;
}


}  // namespace percept::stages
