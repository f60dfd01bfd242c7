// The imported OpenCV inriaperson model run by our detector, against OpenCV's
// own cv::dpm::DPMDetector on the same images (../shared/datasets/2d).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/dpm.hpp>
#include <opencv2/imgcodecs.hpp>

#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/part_model.h"

namespace percept::recognition2d {
namespace {

const std::string kData = std::string(PERCEPT_SHARED_DATASETS) + "/2d";
const std::string kModel = kData + "/opencv-contrib-dpm-inriaperson/inriaperson.xml";

#define SKIP_WITHOUT_DATA()                                                    \
  if (!std::filesystem::exists(kModel))                                        \
  GTEST_SKIP() << "shared dataset 2d/opencv-contrib-dpm-inriaperson is absent: " << kModel

struct Reference {
  Box box;
  double score;
};

// OpenCV's detections, boxes as [x, x + width) like ours.
std::vector<Reference> OpenCvDetections(const std::string& image_path) {
  cv::Ptr<cv::dpm::DPMDetector> det = cv::dpm::DPMDetector::create({kModel});
  cv::Mat im = cv::imread(image_path, cv::IMREAD_COLOR);
  std::vector<cv::dpm::DPMDetector::ObjectDetection> objs;
  det->detect(im, objs);
  std::vector<Reference> out;
  for (const auto& o : objs) {
    out.push_back({Box{static_cast<double>(o.rect.x), static_cast<double>(o.rect.y),
                       static_cast<double>(o.rect.x + o.rect.width),
                       static_cast<double>(o.rect.y + o.rect.height)},
                   o.score});
  }
  return out;
}

TEST(InriaPerson, ImportsTheOpenCvModel) {
  SKIP_WITHOUT_DATA();
  StatusOr<PartModel> m = ReadAnyPartModel(kModel);
  ASSERT_TRUE(m.ok()) << m.status().message();
  EXPECT_EQ(m->sbin, 8);
  EXPECT_EQ(m->interval, 5);
  EXPECT_DOUBLE_EQ(m->threshold, -0.5);
  ASSERT_EQ(m->components.size(), 2u);
  for (const Component& c : m->components) {
    EXPECT_EQ(c.root.width, 5);
    EXPECT_EQ(c.root.height, 15);
    ASSERT_EQ(c.parts.size(), 8u);
    for (const Part& p : c.parts) {
      EXPECT_EQ(p.filter.width, 6);
      EXPECT_EQ(p.filter.height, 6);
      EXPECT_EQ(p.level_offset, 5);
    }
  }
  // The second component mirrors the first (voc-release's mirrored pair):
  // anchors reflect about the 10-cell-wide root at part resolution.
  for (size_t i = 0; i < 8; ++i) {
    EXPECT_EQ(m->components[1].parts[i].anchor.x(),
              10 - 6 - m->components[0].parts[i].anchor.x());
  }
}

// Every OpenCV detection is found by ours (IoU >= 0.8), and our score is at
// least the cascade's (ours is exact inference; the cascade prunes and limits
// part displacements to 4 cells), within the interpolation difference of the
// image resizing (we shrink with area averaging, OpenCV bilinearly).
TEST(InriaPerson, FindsOpenCvsDetectionsOnTheVocDemoImages) {
  SKIP_WITHOUT_DATA();
  StatusOr<PartModel> m = ReadAnyPartModel(kModel);
  ASSERT_TRUE(m.ok()) << m.status().message();
  int compared = 0;
  for (const char* name : {"000034.jpg", "000061.jpg", "000084.jpg"}) {
    const std::string path = kData + "/voc-dpm-demo/" + name;
    StatusOr<Image> im = ReadImage(path);
    ASSERT_TRUE(im.ok()) << im.status().message();
    DetectOptions opt;
    opt.threads = 2;
    opt.clip_to_image = false;
    opt.inference = Inference::kExact;
    const std::vector<Detection> ours = DetectParts(*m, *im, opt);
    const std::vector<Reference> ref = OpenCvDetections(path);
    std::printf("%s: %zu detections (OpenCV %zu)\n", name, ours.size(), ref.size());
    for (size_t i = 0; i < ours.size() && i < 5; ++i) {
      std::printf("  ours   %.3f  [%.1f %.1f %.1f %.1f]\n", ours[i].score, ours[i].box.x1,
                  ours[i].box.y1, ours[i].box.x2, ours[i].box.y2);
    }
    for (const Reference& r : ref) {
      std::printf("  opencv %.3f  [%.1f %.1f %.1f %.1f]\n", r.score, r.box.x1, r.box.y1, r.box.x2,
                  r.box.y2);
      double best_iou = 0, score = 0;
      for (const Detection& d : ours) {
        const double iou = IoU(d.box, r.box);
        if (iou > best_iou) {
          best_iou = iou;
          score = d.score;
        }
      }
      EXPECT_GE(best_iou, 0.8) << name;
      EXPECT_GE(score, r.score - 0.15) << name;
      ++compared;
    }
  }
  EXPECT_GE(compared, 1);
}

TEST(InriaPerson, ImportsTheCascade) {
  SKIP_WITHOUT_DATA();
  StatusOr<PartModel> m = ReadAnyPartModel(kModel);
  ASSERT_TRUE(m.ok()) << m.status().message();
  ASSERT_TRUE(m->HasCascade());
  EXPECT_EQ(m->pca_dims, 6);
  ASSERT_EQ(m->pca_coeff.size(), 32u * 6u);
  // The last PCA direction is the truncation feature.
  for (int r = 0; r < 32; ++r) EXPECT_EQ(m->pca_coeff[static_cast<size_t>(r) * 6 + 5], r == 31 ? 1.f : 0.f);
  for (const Component& c : m->components) {
    EXPECT_EQ(c.cascade.root.width, 5);
    EXPECT_EQ(c.cascade.root.height, 15);
    EXPECT_EQ(c.cascade.root.dims, 6);
    ASSERT_EQ(c.cascade.parts.size(), 8u);
    ASSERT_EQ(c.cascade.order.size(), 18u);
    EXPECT_EQ(c.cascade.order[1], 7);   // OpenCV's 8: the 8th part first
    EXPECT_EQ(c.cascade.order[9], -1);  // then the full root
    ASSERT_EQ(c.cascade.thresholds.size(), 36u);
    EXPECT_DOUBLE_EQ(c.cascade.thresholds[35], -0.5);
  }
}

std::vector<std::string> AllImages() {
  std::vector<std::string> out;
  for (const char* dir : {"/voc-dpm-demo", "/mmpose-coco-samples"}) {
    if (!std::filesystem::is_directory(kData + dir)) continue;
    for (const auto& e : std::filesystem::directory_iterator(kData + dir)) {
      if (e.path().extension() == ".jpg") out.push_back(e.path().string());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

// Our star cascade finds every OpenCV detection (IoU >= 0.8) with a score
// within 0.1 of OpenCV's. Our pyramid is not OpenCV's (we shrink with area
// averaging and round cell counts half up, OpenCV bilinearly and half to
// even), so two near-equal hypotheses may swap in the non-maximum
// suppression: a detection missed after NMS must then be among our
// candidates before NMS, within 0.02 of the score of the one that won.
TEST(InriaPerson, CascadeFindsOpenCvsDetections) {
  SKIP_WITHOUT_DATA();
  StatusOr<PartModel> m = ReadAnyPartModel(kModel);
  ASSERT_TRUE(m.ok()) << m.status().message();
  ASSERT_TRUE(m->HasCascade());
  const std::vector<std::string> images = AllImages();
  if (images.empty()) GTEST_SKIP() << "no voc-dpm-demo / mmpose-coco-samples images in " << kData;
  int compared = 0, direct = 0;
  for (const std::string& path : images) {
    StatusOr<Image> im = ReadImage(path);
    ASSERT_TRUE(im.ok()) << im.status().message();
    DetectOptions opt;
    opt.threads = 2;
    opt.clip_to_image = false;
    opt.inference = Inference::kCascade;
    const std::vector<Detection> ours = DetectParts(*m, *im, opt);
    DetectOptions all = opt;
    all.nms_overlap = 1.0;
    const std::vector<Detection> candidates = DetectParts(*m, *im, all);
    const std::vector<Reference> ref = OpenCvDetections(path);
    std::printf("%s: cascade %zu detections (OpenCV %zu)\n", path.c_str(), ours.size(), ref.size());
    for (const Reference& r : ref) {
      double best_iou = 0, score = 0;
      Box best_box;
      for (const Detection& d : ours) {
        const double iou = IoU(d.box, r.box);
        if (iou > best_iou) {
          best_iou = iou;
          score = d.score;
          best_box = d.box;
        }
      }
      std::printf("  opencv %.3f [%.0f %.0f %.0f %.0f]  cascade IoU %.3f score %.3f\n", r.score,
                  r.box.x1, r.box.y1, r.box.x2, r.box.y2, best_iou, score);
      ++compared;
      if (best_iou >= 0.8) {
        ++direct;
        EXPECT_NEAR(score, r.score, 0.1) << path;
        continue;
      }
      // A near tie lost in the NMS: the candidate at OpenCV's box, against
      // the winner that overlaps it.
      double cand = -1e9;
      for (const Detection& d : candidates) {
        if (IoU(d.box, r.box) >= 0.8) cand = std::max(cand, d.score);
      }
      double winner = -1e9;
      for (const Detection& d : ours) {
        if (OverlapOverFirst(r.box, d.box) > 0.5) winner = std::max(winner, d.score);
      }
      std::printf("    near tie: candidate %.3f vs the winner %.3f\n", cand, winner);
      EXPECT_NEAR(cand, r.score, 0.1) << path;
      EXPECT_GE(cand, winner - 0.02) << path;
    }
  }
  EXPECT_GE(compared, 4);
  EXPECT_GE(direct, compared - 1);
}

// The cascade's scores are those of exact inference at the same boxes, or
// lower (pruning, the 4-cell window); and it is faster.
TEST(InriaPerson, CascadeAgreesWithExactInference) {
  SKIP_WITHOUT_DATA();
  StatusOr<PartModel> m = ReadAnyPartModel(kModel);
  ASSERT_TRUE(m.ok()) << m.status().message();
  const std::string path = kData + "/voc-dpm-demo/000061.jpg";
  StatusOr<Image> im = ReadImage(path);
  if (!im.ok()) GTEST_SKIP() << "absent: " << path;
  const FeaturePyramid pyr = BuildPyramidFor(*m, *im, 2);
  DetectOptions opt;
  opt.threads = 2;
  opt.clip_to_image = false;
  opt.nms_overlap = 1.0;
  opt.use_model_threshold = false;
  opt.threshold = -1.2;  // below the model's -0.5: more hypotheses to compare
  opt.inference = Inference::kExact;
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<Detection> exact = DetectParts(*m, pyr, opt);
  const auto t1 = std::chrono::steady_clock::now();
  opt.inference = Inference::kCascade;
  const std::vector<Detection> cascade = DetectParts(*m, pyr, opt);
  const auto t2 = std::chrono::steady_clock::now();
  std::printf("000061: exact %zu candidates in %.1f ms, cascade %zu in %.1f ms (pyramid excluded)\n",
              exact.size(), std::chrono::duration<double, std::milli>(t1 - t0).count(),
              cascade.size(), std::chrono::duration<double, std::milli>(t2 - t1).count());
  ASSERT_FALSE(cascade.empty());
  int equal = 0;
  for (const Detection& c : cascade) {
    const Detection* e = nullptr;
    for (const Detection& d : exact) {
      if (d.level == c.level && d.component == c.component && d.box.x1 == c.box.x1 &&
          d.box.y1 == c.box.y1) {
        e = &d;
        break;
      }
    }
    ASSERT_NE(e, nullptr) << "a cascade detection that exact inference lacks";
    EXPECT_LE(c.score, e->score + 1e-3);
    if (std::abs(c.score - e->score) < 1e-3) ++equal;
  }
  // Survivors mostly have their parts within the window: exact scores (on
  // 000061 2 of the 4 above -1.2, among them the detection above -0.5).
  std::printf("000061: %d of %zu cascade scores equal exact inference's\n", equal, cascade.size());
  EXPECT_GE(2 * equal, static_cast<int>(cascade.size()));
  EXPECT_LE(cascade.size(), exact.size());
}

}  // namespace
}  // namespace percept::recognition2d
