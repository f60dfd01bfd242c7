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

TEST(PartTraining, FaceStarModelFindsAfwFaces) {
  const std::string train_dir = kData + "/2d/faces-helen-train-crops";
  const std::string afw = kData + "/2d/faces-afw";
  if (!fs::exists(train_dir) || !fs::exists(afw) || !fs::exists(kData + "/sfm"))
    GTEST_SKIP() << "shared datasets 2d/faces-helen-train-crops, 2d/faces-afw or sfm/ are absent";
  const LandmarkGroups groups = FaceLandmarkGroups();
  std::vector<AnnotatedObject> objects;
  for (const std::string& pts : Files(train_dir, {".pts"})) {
    StatusOr<Shape> s = ReadPts(pts, 68);
    ASSERT_TRUE(s.ok()) << s.status().message();
    objects.push_back(FaceObject(fs::path(pts).replace_extension(".jpg").string(), *s, groups));
  }
  ASSERT_EQ(objects.size(), 870u);
  std::vector<std::string> negatives;
  for (const char* d : {"/sfm/herz-jesus-p8", "/sfm/sceaux-castle", "/sfm/middlebury-templesparsering", "/calib/opencv-chessboard"})
    for (const std::string& f : Files(kData + d, {".jpg", ".png"})) negatives.push_back(f);
  ASSERT_GE(negatives.size(), 30u);
  PartTrainOptions opt;
  opt.name = "face";
  opt.part_names = groups.names;
  opt.threads = 2;
  PartTrainReport report;
  StatusOr<PartModel> model = TrainPartModel(objects, negatives, opt, &report);
  ASSERT_TRUE(model.ok()) << model.status().message();
  std::printf("trained on %d faces (%d skipped), %d negative images; threshold %.3f (positives: median %.2f, "
              "95%% above %.2f; negatives %.2f)\n",
              report.objects, report.skipped, report.negative_images, model->threshold, report.positive_median,
              report.positive_threshold, report.negative_threshold);
  EXPECT_GE(report.objects, 800);

  // AFW photos: every PHOTO_N.pts is a face of PHOTO.jpg.
  std::map<std::string, std::vector<Box>> truth_by_photo;
  for (const std::string& pts : Files(afw, {".pts"})) {
    const std::string stem = fs::path(pts).stem().string();
    const std::string photo = stem.substr(0, stem.rfind('_'));
    StatusOr<Shape> s = ReadPts(pts, 68);
    ASSERT_TRUE(s.ok()) << s.status().message();
    truth_by_photo[photo].push_back(FaceObject("", *s, groups).box);
  }
  std::vector<std::vector<Box>> truth;
  std::vector<ScoredBox> detections;
  DetectOptions dop;
  dop.use_model_threshold = false;
  dop.threshold = model->threshold - 3.0;
  dop.threads = 2;
  int faces = 0;
  for (const auto& [photo, boxes] : truth_by_photo) {
    StatusOr<Image> im = ReadImage(afw + "/" + photo + ".jpg");
    ASSERT_TRUE(im.ok()) << im.status().message();
    const int index = static_cast<int>(truth.size());
    truth.push_back(boxes);
    faces += static_cast<int>(boxes.size());
    for (const Detection& d : DetectParts(*model, *im, dop)) detections.push_back({index, d.box, d.score});
  }
  // The same with NMS by intersection over union (0.3), which also drops the
  // larger boxes around a found face that voc-release's overlap keeps.
  {
    DetectOptions iou = dop;
    iou.nms_over_union = true;
    iou.nms_overlap = 0.3;
    std::vector<ScoredBox> d2;
    size_t index = 0;
    for (const auto& [photo, boxes] : truth_by_photo) {
      StatusOr<Image> im = ReadImage(afw + "/" + photo + ".jpg");
      ASSERT_TRUE(im.ok());
      for (const Detection& d : DetectParts(*model, *im, iou)) d2.push_back({static_cast<int>(index), d.box, d.score});
      ++index;
    }
    std::vector<ScoredBox> kept2;
    for (const ScoredBox& d : d2)
      if (d.score >= model->threshold) kept2.push_back(d);
    int right2 = 0;
    AveragePrecision(kept2, truth, 0.5, &right2);
    const double ap_iou = AveragePrecision(d2, truth, 0.5);
    std::printf("AFW with NMS by IoU 0.3: AP@0.5 %.3f; at the threshold %zu detections, %d right\n", ap_iou,
                kept2.size(), right2);
    EXPECT_GT(ap_iou, 0.88);  // measured 0.938
  }
  int tp = 0;
  const double ap = AveragePrecision(detections, truth, 0.5, &tp);
  int above = 0;
  std::vector<ScoredBox> kept;
  for (const ScoredBox& d : detections)
    if (d.score >= model->threshold) kept.push_back(d);
  above = static_cast<int>(kept.size());
  int tp_kept = 0;
  AveragePrecision(kept, truth, 0.5, &tp_kept);
  std::printf("AFW: %zu photos, %d annotated faces; AP@0.5 %.3f; %d of them found among %zu detections "
              "(%d above the model's threshold, %d of them right)\n",
              truth.size(), faces, ap, tp, detections.size(), above, tp_kept);
  for (double t : {-10.0, 0.0, 10.0, 20.0, 30.0}) {
    std::vector<ScoredBox> above_t;
    for (const ScoredBox& d : detections)
      if (d.score >= t) above_t.push_back(d);
    int right = 0;
    AveragePrecision(above_t, truth, 0.5, &right);
    std::printf("  score >= %.0f: %zu detections, precision %.3f, recall %.3f\n", t, above_t.size(),
                above_t.empty() ? 1.0 : double(right) / above_t.size(), double(right) / faces);
  }
  // Measured 2026-12-23: AP 0.871, recall 0.966 at the model's threshold
  // (precision 0.540 there, unannotated faces counted as false).
  EXPECT_GT(ap, 0.80);
  EXPECT_GE(tp_kept, static_cast<int>(0.9 * faces));
}

}  // namespace
}  // namespace percept::recognition2d
