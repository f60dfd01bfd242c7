// Part-model training on synthetic images (an object of two dark blobs on a
// bright plate, over textured backgrounds), the face annotation helper, and
// average precision on hand-made rankings.
#include "percept/recognition2d/train_parts.h"

#include <filesystem>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace percept::recognition2d {
namespace {

namespace fs = std::filesystem;

TEST(AveragePrecision, IsTheAreaUnderThePrecisionEnvelope) {
  const std::vector<std::vector<Box>> truth = {{{0, 0, 10, 10}, {20, 0, 30, 10}}, {}};
  // Right (0.9), a false one in the empty image (0.8), a duplicate of the
  // first truth (0.75), the second truth (0.7).
  const std::vector<ScoredBox> dets = {
      {0, {0, 0, 10, 10}, 0.9}, {1, {0, 0, 10, 10}, 0.8}, {0, {1, 0, 11, 10}, 0.75}, {0, {20, 0, 30, 10}, 0.7}};
  int tp = 0;
  // Precision 1, 1/2, 1/3, 1/2 at recall 1/2, 1/2, 1/2, 1: 0.5 * 1 + 0.5 * 0.5.
  EXPECT_NEAR(AveragePrecision(dets, truth, 0.5, &tp), 0.75, 1e-12);
  EXPECT_EQ(tp, 2);
  EXPECT_NEAR(AveragePrecision({}, truth), 0.0, 1e-12);
}

TEST(FaceObject, BoxSpansThePointsAndPartsAreGroupMeans) {
  Eigen::Matrix<double, Eigen::Dynamic, 2> pts(68, 2);
  for (int i = 0; i < 68; ++i) pts.row(i) << 10 + i, 50 - (i % 7);
  const LandmarkGroups g = FaceLandmarkGroups();
  ASSERT_EQ(g.names.size(), g.points.size());
  const AnnotatedObject o = FaceObject("x.jpg", pts, g);
  EXPECT_DOUBLE_EQ(o.box.x1, 9.5);
  EXPECT_DOUBLE_EQ(o.box.x2, 77.5);
  EXPECT_DOUBLE_EQ(o.box.y1, 43.5);
  ASSERT_EQ(o.parts.size(), g.names.size());
  const size_t eye = static_cast<size_t>(std::find(g.names.begin(), g.names.end(), "eye_right") - g.names.begin());
  EXPECT_DOUBLE_EQ(o.parts[eye].x(), 10 + (36 + 41) / 2.0);
}

// A 160 x 160 textured image; with `object`, a bright plate at `box` with two
// dark blobs (the parts) at a third and two thirds of its width.
cv::Mat Synthetic(std::mt19937* rng, bool object, Box* box, std::vector<Eigen::Vector2d>* parts) {
  cv::Mat im(160, 160, CV_8UC3);
  cv::randu(im, cv::Scalar::all(40), cv::Scalar::all(170));
  cv::GaussianBlur(im, im, cv::Size(0, 0), 1.5);
  std::uniform_real_distribution<double> u(0, 1);
  for (int k = 0; k < 4; ++k)  // clutter: lines
    cv::line(im, cv::Point(int(160 * u(*rng)), int(160 * u(*rng))), cv::Point(int(160 * u(*rng)), int(160 * u(*rng))),
             cv::Scalar::all(255 * u(*rng)), 2);
  if (!object) return im;
  const double side = 56 + 16 * u(*rng), x = 10 + (150 - side - 10) * u(*rng), y = 10 + (150 - side - 10) * u(*rng);
  *box = {x, y, x + side, y + side};
  cv::rectangle(im, cv::Point2d(x, y), cv::Point2d(x + side, y + side), cv::Scalar::all(230), cv::FILLED);
  parts->clear();
  for (double f : {1.0 / 3.0, 2.0 / 3.0}) {
    const Eigen::Vector2d c(x + f * side + 2 * (u(*rng) - 0.5), y + 0.45 * side + 2 * (u(*rng) - 0.5));
    cv::circle(im, cv::Point2d(c.x(), c.y()), side / 9, cv::Scalar::all(20), cv::FILLED, cv::LINE_AA);
    parts->push_back(c);
  }
  return im;
}

TEST(TrainPartModel, LearnsASyntheticTwoPartObject) {
  const std::string dir = (fs::path(::testing::TempDir()) / "train_parts_synthetic").string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::mt19937 rng(3);
  std::vector<AnnotatedObject> objects;
  std::vector<std::string> negatives;
  for (int i = 0; i < 40; ++i) {
    AnnotatedObject o;
    const cv::Mat im = Synthetic(&rng, true, &o.box, &o.parts);
    o.image_path = dir + "/pos" + std::to_string(i) + ".png";
    ASSERT_TRUE(cv::imwrite(o.image_path, im));
    objects.push_back(o);
  }
  for (int i = 0; i < 6; ++i) {
    negatives.push_back(dir + "/neg" + std::to_string(i) + ".png");
    Box unused;
    std::vector<Eigen::Vector2d> none;
    ASSERT_TRUE(cv::imwrite(negatives.back(), Synthetic(&rng, false, &unused, &none)));
  }
  PartTrainOptions opt;
  opt.root_cells = 5;
  opt.part_cells = 3;
  opt.threads = 2;
  PartTrainReport report;
  StatusOr<PartModel> model = TrainPartModel(objects, negatives, opt, &report);
  ASSERT_TRUE(model.ok()) << model.status().message();
  EXPECT_EQ(report.objects + report.skipped, 40);
  EXPECT_GE(report.objects, 30);
  ASSERT_EQ(model->components[0].parts.size(), 2u);
  EXPECT_LT(report.training_error[0], 0.05);  // the root separates plates from clutter
  // New images: the best detection is the object.
  int right = 0;
  for (int i = 0; i < 10; ++i) {
    Box truth;
    std::vector<Eigen::Vector2d> parts;
    const std::string path = dir + "/test" + std::to_string(i) + ".png";
    ASSERT_TRUE(cv::imwrite(path, Synthetic(&rng, true, &truth, &parts)));
    StatusOr<Image> im = ReadImage(path);
    ASSERT_TRUE(im.ok());
    DetectOptions dop;
    dop.use_model_threshold = false;
    dop.threshold = -1e9;
    const std::vector<Detection> d = DetectParts(*model, *im, dop);
    if (!d.empty() && IoU(d[0].box, truth) >= 0.5) ++right;
  }
  EXPECT_GE(right, 9);
}

}  // namespace
}  // namespace percept::recognition2d
