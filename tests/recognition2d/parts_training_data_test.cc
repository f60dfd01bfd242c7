// Learning a pictorial-structure face model (root + 9 parts over groups of
// the 68 landmarks, star springs by maximum likelihood, SVM appearance with
// hard-negative mining) on the 870 HELEN crops, with the SfM image sets
// (buildings, a plaster temple: no faces) as negatives, then detecting faces
// in the full AFW photos: average precision at IoU >= 0.5 against the boxes
// of every annotated face (landmark extents). ../shared/datasets (skipped
// when absent).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/shape.h"
#include "percept/recognition2d/train_parts.h"

namespace percept::recognition2d {
namespace {

namespace fs = std::filesystem;
const std::string kData = std::string(PERCEPT_SHARED_DATASETS);

std::vector<std::string> Files(const std::string& dir, const std::vector<std::string>& exts) {
  std::vector<std::string> out;
  if (!fs::exists(dir)) return out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (e.is_regular_file() && std::find(exts.begin(), exts.end(), ext) != exts.end()) out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The 870 HELEN faces (boxes and group parts) and the negative images.
void LoadTraining(std::vector<AnnotatedObject>* objects, std::vector<std::string>* negatives) {
  const LandmarkGroups groups = FaceLandmarkGroups();
  for (const std::string& pts : Files(kData + "/2d/faces-helen-train-crops", {".pts"})) {
    StatusOr<Shape> s = ReadPts(pts, 68);
    ASSERT_TRUE(s.ok()) << s.status().message();
    objects->push_back(FaceObject(fs::path(pts).replace_extension(".jpg").string(), *s, groups));
  }
  ASSERT_EQ(objects->size(), 870u);
  for (const char* d : {"/sfm/herz-jesus-p8", "/sfm/sceaux-castle", "/sfm/middlebury-templesparsering", "/calib/opencv-chessboard"})
    for (const std::string& f : Files(kData + d, {".jpg", ".png"})) negatives->push_back(f);
  ASSERT_GE(negatives->size(), 30u);
}

struct AfwResult {
  int faces = 0;
  double ap = 0;        // voc-release's suppression
  double ap_union = 0;  // NMS by IoU 0.3
  int found_at_threshold = 0;
};

// Faces of the full AFW photos: every PHOTO_N.pts is a face of PHOTO.jpg.
void EvaluateOnAfw(const PartModel& model, AfwResult* out) {
  const std::string afw = kData + "/2d/faces-afw";
  const LandmarkGroups groups = FaceLandmarkGroups();
  std::map<std::string, std::vector<Box>> truth_by_photo;
  for (const std::string& pts : Files(afw, {".pts"})) {
    const std::string stem = fs::path(pts).stem().string();
    const std::string photo = stem.substr(0, stem.rfind('_'));
    StatusOr<Shape> s = ReadPts(pts, 68);
    ASSERT_TRUE(s.ok()) << s.status().message();
    truth_by_photo[photo].push_back(FaceObject("", *s, groups).box);
  }
  std::vector<std::vector<Box>> truth;
  for (const auto& [photo, boxes] : truth_by_photo) {
    truth.push_back(boxes);
    out->faces += static_cast<int>(boxes.size());
  }
  DetectOptions dop;
  dop.use_model_threshold = false;
  dop.threshold = model.threshold - 3.0;
  dop.threads = 2;
  // The same with NMS by intersection over union (0.3), which also drops the
  // larger boxes around a found face that voc-release's overlap keeps.
  DetectOptions by_union = dop;
  by_union.nms_over_union = true;
  by_union.nms_overlap = 0.3;
  std::vector<ScoredBox> detections, detections_union;
  int index = 0;
  for (const auto& [photo, boxes] : truth_by_photo) {
    StatusOr<Image> im = ReadImage(afw + "/" + photo + ".jpg");
    ASSERT_TRUE(im.ok()) << im.status().message();
    for (const Detection& d : DetectParts(model, *im, dop)) detections.push_back({index, d.box, d.score});
    for (const Detection& d : DetectParts(model, *im, by_union)) detections_union.push_back({index, d.box, d.score});
    ++index;
  }
  int tp = 0;
  out->ap = AveragePrecision(detections, truth, 0.5, &tp);
  out->ap_union = AveragePrecision(detections_union, truth, 0.5);
  std::vector<ScoredBox> kept;
  for (const ScoredBox& d : detections)
    if (d.score >= model.threshold) kept.push_back(d);
  AveragePrecision(kept, truth, 0.5, &out->found_at_threshold);
  std::printf("AFW: %zu photos, %d annotated faces; AP@0.5 %.3f (NMS by IoU 0.3: %.3f); %d of them found among "
              "%zu detections (%zu above the model's threshold, %d of them right)\n",
              truth.size(), out->faces, out->ap, out->ap_union, tp, detections.size(), kept.size(),
              out->found_at_threshold);
  for (double t : {-10.0, 0.0, 10.0, 20.0, 30.0}) {
    std::vector<ScoredBox> above_t;
    for (const ScoredBox& d : detections)
      if (d.score >= t) above_t.push_back(d);
    int right = 0;
    AveragePrecision(above_t, truth, 0.5, &right);
    std::printf("  score >= %.0f: %zu detections, precision %.3f, recall %.3f\n", t, above_t.size(),
                above_t.empty() ? 1.0 : double(right) / above_t.size(), double(right) / out->faces);
  }
}

bool HaveData() {
  return fs::exists(kData + "/2d/faces-helen-train-crops") && fs::exists(kData + "/2d/faces-afw") &&
         fs::exists(kData + "/sfm");
}
constexpr const char* kNoData = "shared datasets 2d/faces-helen-train-crops, 2d/faces-afw or sfm/ are absent";

TEST(PartTraining, FaceStarModelFindsAfwFaces) {
  if (!HaveData()) GTEST_SKIP() << kNoData;
  std::vector<AnnotatedObject> objects;
  std::vector<std::string> negatives;
  ASSERT_NO_FATAL_FAILURE(LoadTraining(&objects, &negatives));
  PartTrainOptions opt;
  opt.name = "face";
  opt.part_names = FaceLandmarkGroups().names;
  opt.threads = 2;
  PartTrainReport report;
  StatusOr<PartModel> model = TrainPartModel(objects, negatives, opt, &report);
  ASSERT_TRUE(model.ok()) << model.status().message();
  std::printf("trained on %d faces (%d skipped), %d negative images; threshold %.3f (positives: median %.2f, "
              "95%% above %.2f; negatives %.2f)\n",
              report.objects, report.skipped, report.negative_images, model->threshold, report.positive_median,
              report.positive_threshold, report.negative_threshold);
  EXPECT_GE(report.objects, 800);
  AfwResult r;
  ASSERT_NO_FATAL_FAILURE(EvaluateOnAfw(*model, &r));
  // Measured 2026-12-23: AP 0.871 (0.938 with NMS by IoU), recall 0.966 at
  // the model's threshold (precision 0.540 there, unannotated faces counted
  // as false).
  EXPECT_GT(r.ap, 0.80);
  EXPECT_GT(r.ap_union, 0.88);
  EXPECT_GE(r.found_at_threshold, static_cast<int>(0.9 * r.faces));
}

// The stretch goal of training from boxes alone: the same faces without
// their landmark groups, 8 latent parts (voc-release's count) placed by the
// model itself, against the same without the joint SVM.
TEST(PartTraining, FaceModelFromBoxesAloneFindsAfwFaces) {
  if (!HaveData()) GTEST_SKIP() << kNoData;
  std::vector<AnnotatedObject> objects;
  std::vector<std::string> negatives;
  ASSERT_NO_FATAL_FAILURE(LoadTraining(&objects, &negatives));
  for (AnnotatedObject& o : objects) o.parts.clear();
  PartTrainOptions opt;
  opt.name = "face";
  opt.latent_parts = 8;
  opt.threads = 2;
  PartTrainReport report;
  StatusOr<PartModel> model = TrainPartModel(objects, negatives, opt, &report);
  ASSERT_TRUE(model.ok()) << model.status().message();
  ASSERT_EQ(model->components[0].parts.size(), 8u);
  std::printf("latent parts: trained on %d faces (%d skipped); threshold %.3f\n", report.objects, report.skipped,
              model->threshold);
  EXPECT_GE(report.objects, 800);
  AfwResult r;
  ASSERT_NO_FATAL_FAILURE(EvaluateOnAfw(*model, &r));
  // The same without the joint SVM's rounds (filter by filter only).
  opt.latent_joint_rounds = 0;
  StatusOr<PartModel> per_filter = TrainPartModel(objects, negatives, opt, nullptr);
  ASSERT_TRUE(per_filter.ok()) << per_filter.status().message();
  AfwResult rf;
  ASSERT_NO_FATAL_FAILURE(EvaluateOnAfw(*per_filter, &rf));
  std::printf("AP@0.5 (NMS by IoU 0.3): latent parts %.3f (%.3f), without the joint SVM %.3f (%.3f)\n", r.ap,
              r.ap_union, rf.ap, rf.ap_union);
  // Measured 2026-12-24: latent parts with the joint SVM AP 0.903, 0.940 with
  // NMS by IoU, 202 of the 203 faces found at the threshold (among 513
  // detections); without it 0.833 and 0.909 (183 among 308). The root filter
  // alone on the same boxes: 0.833 and 0.806 (191 among 1066; see
  // docs/benchmarks.md). With the landmark groups as annotated parts: 0.871
  // and 0.938 (the test above).
  EXPECT_GT(r.ap, 0.85);
  EXPECT_GT(r.ap_union, 0.90);
  EXPECT_GT(r.ap, rf.ap + 0.03);
  EXPECT_GE(r.found_at_threshold, static_cast<int>(0.95 * r.faces));
}

}  // namespace
}  // namespace percept::recognition2d
