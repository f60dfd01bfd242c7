// The imported OpenCV inriaperson model run by our detector, against OpenCV's
// own cv::dpm::DPMDetector on the same images (../shared/datasets/2d).
#include <chrono>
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

}  // namespace
}  // namespace percept::recognition2d
