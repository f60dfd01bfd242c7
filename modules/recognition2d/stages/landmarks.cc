// landmarks_2d: images + a landmark model -> landmarks/: NAME.pts (the most
// prominent face's points, one "x y" line each, 0-based pixels) per image,
// summary.json (face found or assumed, its box, confidence), and with
// `visualize` NAME.png with the points and the model's tree drawn.
#include <filesystem>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "percept/core/atomic_file.h"
#include "percept/core/progress.h"
#include "percept/recognition2d/landmarks.h"
#include "percept/stages/images_artifact.h"
#include "recognition2d_stages_internal.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;
namespace r2d = recognition2d;

Status DrawLandmarks(const std::string& image_path, const std::string& out_path,
                     const r2d::LandmarkModel& model, const r2d::LandmarkResult& r) {
  cv::Mat im = cv::imread(image_path, cv::IMREAD_COLOR);
  if (im.empty()) return IoError(image_path + ": cannot decode the image for drawing");
  auto pt = [&](Eigen::Index i) {
    return cv::Point(static_cast<int>(std::lround(r.shape(i, 0))), static_cast<int>(std::lround(r.shape(i, 1))));
  };
  const int thick = std::max(1, static_cast<int>(std::lround(std::max(im.cols, im.rows) / 500.0)));
  const cv::Scalar yellow(0, 220, 255);
  if (r.shape.rows() == 68) {
    // The iBUG contours: jaw, brows, nose ridge and base, eyes and lips (closed).
    static constexpr int kParts[][3] = {{0, 16, 0},  {17, 21, 0}, {22, 26, 0}, {27, 30, 0}, {31, 35, 0},
                                        {36, 41, 1}, {42, 47, 1}, {48, 59, 1}, {60, 67, 1}};
    for (const auto& part : kParts) {
      for (int i = part[0]; i < part[1]; ++i) cv::line(im, pt(i), pt(i + 1), yellow, thick);
      if (part[2]) cv::line(im, pt(part[1]), pt(part[0]), yellow, thick);
    }
  } else if (!model.levels.empty()) {
    const r2d::LandmarkLevel& last = model.levels.back();
    for (const auto& e : last.edges)
      cv::line(im, pt(last.points[static_cast<size_t>(e[0])]), pt(last.points[static_cast<size_t>(e[1])]), yellow,
               thick);
  }
  for (Eigen::Index i = 0; i < r.shape.rows(); ++i) cv::circle(im, pt(i), 2 * thick, cv::Scalar(0, 200, 0), cv::FILLED);
  const cv::Scalar box_colour = r.face_found ? cv::Scalar(255, 120, 0) : cv::Scalar(0, 0, 255);
  cv::rectangle(im, cv::Point(static_cast<int>(r.face.x1), static_cast<int>(r.face.y1)),
                cv::Point(static_cast<int>(r.face.x2), static_cast<int>(r.face.y2)), box_colour, thick);
  return WritePng(out_path, im);
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(ImageList list, ReadImageList(ctx.InputPath("images")));
  const std::string model_path = p["model"];
  PERCEPT_ASSIGN_OR_RETURN(r2d::LandmarkModel model, r2d::ReadLandmarkModel(model_path));
  r2d::LocateOptions opt;
  if (p.contains("face_cascade") && !p["face_cascade"].is_null()) opt.face_cascade = p["face_cascade"];
  const bool visualize = p["visualize"];
  const std::string dir = ctx.output_dir() + "/landmarks";
  PERCEPT_RETURN_IF_ERROR(MakeDirs(dir));
  json images = json::array();
  size_t no_face = 0;
  double conf_sum = 0;
  Progress progress("landmarks_2d", list.images.size(), "images");
  for (const ImportedImage& info : list.images) {
    PERCEPT_RETURN_IF_ERROR(ctx.Tick());
    PERCEPT_ASSIGN_OR_RETURN(r2d::Image image, r2d::ReadImage(info.path));
    PERCEPT_ASSIGN_OR_RETURN(r2d::LandmarkResult r, r2d::LocateLandmarks(model, image, opt));
    const std::string stem = FlatStem(info.name);
    PERCEPT_RETURN_IF_ERROR(r2d::WritePts(dir + "/" + stem + ".pts", r.shape));
    if (!r.face_found) {
      ++no_face;
      spdlog::warn("landmarks_2d: no face found in {}: started from the image centre", info.name);
    }
    conf_sum += r.confidence;
    images.push_back({{"name", info.name},
                      {"pts", stem + ".pts"},
                      {"face_found", r.face_found},
                      {"face_box", {r.face.x1, r.face.y1, r.face.x2, r.face.y2}},
                      {"confidence", r.confidence},
                      {"flagged", !r.face_found}});
    if (visualize) PERCEPT_RETURN_IF_ERROR(DrawLandmarks(info.path, dir + "/" + stem + ".png", model, r));
    progress.Add();
  }
  progress.Finish();
  const json summary = {{"format", "percept-landmarks"},
                        {"version", 1},
                        {"model", model_path},
                        {"method", r2d::LandmarkMethodName(model.method)},
                        {"points", model.shape.size()},
                        {"convention", "NAME.pts: one \"x y\" line per point, 0-based pixel coordinates "
                                       "(pixel centres at integers); flagged: no face was detected, the "
                                       "search started from a face assumed at the image centre"},
                        {"images", images}};
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(dir + "/summary.json", summary.dump(2) + "\n"));
  ctx.AddOutput("landmarks", "landmarks");
  ctx.metrics() = {{"images", list.images.size()}, {"no_face", no_face}};
  if (!list.images.empty()) ctx.metrics()["mean_confidence"] = conf_sum / static_cast<double>(list.images.size());
  spdlog::info("landmarks_2d: {} images, {} without a detected face", list.images.size(), no_face);
  return Status::Ok();
}

}  // namespace

pipeline::StageDef Landmarks2dStage() {
  pipeline::StageDef def;
  def.type = "landmarks_2d";
  def.module = "recognition2d";
  def.version = 2;  // 2: Haar on an area-averaged copy
  def.summary = "Locates facial landmarks (68 points) with a deformable landmark model";
  def.params = {
      ParamSpec::Path("model", pipeline::PathKind::kExistingFile)
          .Required()
          .Doc("landmark model written by `percept train-landmarks`"),
      ParamSpec::Path("face_cascade", pipeline::PathKind::kExistingFile)
          .Optional()
          .Doc("OpenCV Haar face cascade; unset: opencv-data's haarcascade_frontalface_alt2.xml"),
      ParamSpec::Bool("visualize", false).Doc("also write NAME.png with the points and the tree drawn"),
  };
  def.inputs = {{"images", true, "the images (one face each: the most prominent is used)"}};
  def.outputs = {{"landmarks", "landmarks/: NAME.pts per image and summary.json"}};
  def.run = Run;
  return def;
}

}  // namespace percept::stages
