// Part-model training on synthetic images (an object of two dark blobs on a
// bright plate, over textured backgrounds), part annotation files, the face
// annotation helper, and average precision on hand-made rankings.
#include "percept/recognition2d/train_parts.h"

#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "recognition2d/synthetic_object.h"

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

TEST(ReadPartAnnotation, ReadsBoxAndNamedPartsAndNamesErrors) {
  const std::string dir = (fs::path(::testing::TempDir()) / "part_annotations").string();
  fs::create_directories(dir);
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return dir + "/" + name;
  };
  std::vector<std::string> names;
  StatusOr<AnnotatedObject> a =
      ReadPartAnnotation(write("a.parts", "# a plate\nbox 10 20 50 60\nleft 20 35\nright 40 35.5\n"), "a.png", &names);
  ASSERT_TRUE(a.ok()) << a.status().message();
  EXPECT_EQ(names, (std::vector<std::string>{"left", "right"}));
  EXPECT_DOUBLE_EQ(a->box.x2, 50);
  ASSERT_EQ(a->parts.size(), 2u);
  EXPECT_DOUBLE_EQ(a->parts[1].y(), 35.5);
  EXPECT_EQ(a->image_path, "a.png");
  // Another file must list the same parts in the same order.
  StatusOr<AnnotatedObject> b = ReadPartAnnotation(write("b.parts", "box 0 0 9 9\nright 1 1\nleft 2 2\n"), "b.png", &names);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("b.parts:2:1: part 'right': expected 'left'"), std::string::npos)
      << b.status().message();
  StatusOr<AnnotatedObject> c = ReadPartAnnotation(write("c.parts", "left 1 1\n"), "c.png", &names);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("c.parts:1:1: expected \"box X1 Y1 X2 Y2\" first"), std::string::npos)
      << c.status().message();
  StatusOr<AnnotatedObject> d = ReadPartAnnotation(write("d.parts", "box 0 0 9 9\nleft 1 1\n"), "d.png", &names);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("1 parts, the first annotation has 2"), std::string::npos);
  StatusOr<AnnotatedObject> e = ReadPartAnnotation(write("e.parts", "box 0 0 9 9\nleft 1 x\n"), "e.png", &names);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("e.parts:2:1: expected \"NAME X Y\""), std::string::npos);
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

// In the fresh folder `dir`: `count` synthetic plates (the i-th of aspect
// aspect(i)) as training objects and 6 plate-less negative images.
void WriteTrainingSet(const std::string& dir, int count, double (*aspect)(int), std::mt19937* rng,
                      std::vector<AnnotatedObject>* objects, std::vector<std::string>* negatives,
                      double part_jitter = 2.0, bool plate = true) {
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (int i = 0; i < count; ++i) {
    AnnotatedObject o;
    const cv::Mat im = testing::SyntheticObjectImage(rng, true, &o.box, &o.parts, aspect(i), part_jitter, plate);
    o.image_path = dir + "/pos" + std::to_string(i) + ".png";
    ASSERT_TRUE(cv::imwrite(o.image_path, im));
    objects->push_back(o);
  }
  for (int i = 0; i < 6; ++i) {
    negatives->push_back(dir + "/neg" + std::to_string(i) + ".png");
    Box unused;
    std::vector<Eigen::Vector2d> none;
    ASSERT_TRUE(cv::imwrite(negatives->back(), testing::SyntheticObjectImage(rng, false, &unused, &none)));
  }
}

TEST(TrainPartModel, LearnsASyntheticTwoPartObject) {
  const std::string dir = (fs::path(::testing::TempDir()) / "train_parts_synthetic").string();
  std::mt19937 rng(3);
  std::vector<AnnotatedObject> objects;
  std::vector<std::string> negatives;
  ASSERT_NO_FATAL_FAILURE(WriteTrainingSet(dir, 40, [](int) { return 1.0; }, &rng, &objects, &negatives));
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
    ASSERT_TRUE(cv::imwrite(path, testing::SyntheticObjectImage(&rng, true, &truth, &parts)));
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

// A mixture as voc-release starts one: plates half as high as wide and
// plates 1.8 times as high, 24 of each. With two components split by aspect
// each gets a root of its shape, and new plates of either shape are boxed
// better than by one component of the median aspect.
TEST(TrainPartModel, TwoComponentsSplitByAspectFitBothShapes) {
  const std::string dir = (fs::path(::testing::TempDir()) / "train_parts_mixture").string();
  std::mt19937 rng(11);
  std::vector<AnnotatedObject> objects;
  std::vector<std::string> negatives;
  ASSERT_NO_FATAL_FAILURE(
      WriteTrainingSet(dir, 48, [](int i) { return i % 2 ? 1.8 : 0.5; }, &rng, &objects, &negatives));
  std::vector<std::pair<Box, double>> tests;  // truth, aspect
  for (int i = 0; i < 12; ++i) {
    Box truth;
    std::vector<Eigen::Vector2d> parts;
    const double aspect = i % 2 ? 1.8 : 0.5;
    ASSERT_TRUE(cv::imwrite(dir + "/test" + std::to_string(i) + ".png",
                            testing::SyntheticObjectImage(&rng, true, &truth, &parts, aspect)));
    tests.push_back({truth, aspect});
  }
  PartTrainOptions opt;
  opt.root_cells = 5;
  opt.part_cells = 3;
  opt.threads = 2;
  // Mean IoU of the best detection with the truth, and how often the best
  // detection is by the component of the plate's shape.
  auto evaluate = [&](const PartModel& model, double* mean_iou, int* shape_component) {
    *mean_iou = 0;
    *shape_component = 0;
    for (size_t i = 0; i < tests.size(); ++i) {
      StatusOr<Image> im = ReadImage(dir + "/test" + std::to_string(i) + ".png");
      ASSERT_TRUE(im.ok());
      DetectOptions dop;
      dop.use_model_threshold = false;
      dop.threshold = -1e9;
      const std::vector<Detection> d = DetectParts(model, *im, dop);
      ASSERT_FALSE(d.empty());
      *mean_iou += IoU(d[0].box, tests[i].first) / static_cast<double>(tests.size());
      const FeatureMap& root = model.components[static_cast<size_t>(d[0].component)].root;
      if ((root.height > root.width) == (tests[i].second > 1)) ++*shape_component;
    }
  };
  opt.components = 2;
  PartTrainReport report;
  StatusOr<PartModel> mixture = TrainPartModel(objects, negatives, opt, &report);
  ASSERT_TRUE(mixture.ok()) << mixture.status().message();
  ASSERT_EQ(mixture->components.size(), 2u);
  EXPECT_EQ(report.training_error.size(), 6u);  // root and two parts per component
  // Sorted by aspect: the wide plates' component first, then the tall ones'.
  EXPECT_GT(mixture->components[0].root.width, mixture->components[0].root.height);
  EXPECT_GT(mixture->components[1].root.height, mixture->components[1].root.width);
  double mixture_iou = 0;
  int right_component = 0;
  evaluate(*mixture, &mixture_iou, &right_component);
  opt.components = 1;
  StatusOr<PartModel> single = TrainPartModel(objects, negatives, opt, nullptr);
  ASSERT_TRUE(single.ok()) << single.status().message();
  double single_iou = 0;
  int unused = 0;
  evaluate(*single, &single_iou, &unused);
  std::printf("mean IoU of the best detection: two components %.3f (%d of 12 by the plate's shape), one %.3f\n",
              mixture_iou, right_component, single_iou);
  EXPECT_GE(right_component, 11);
  EXPECT_GT(mixture_iou, 0.7);
  EXPECT_GT(mixture_iou, single_iou + 0.1);
  // Too few objects per component is refused.
  opt.components = 5;
  EXPECT_EQ(TrainPartModel(objects, negatives, opt, nullptr).status().code(), StatusCode::kInvalidArgument);
}

// Training from boxes alone: two dark blobs without their plate (the box is
// where the plate would be), each wandering up to 6 px from its rest place in
// x and y. The two latent parts, put where the root filter has most weight,
// must settle on the blobs and follow them in new images better than the
// blobs' rest places relative to the box could. (With the plate drawn, the
// parts settle on its corners, the strongest structure, which do not
// wander.)
TEST(TrainPartModel, LatentPartsFromBoxesAloneFollowWanderingBlobs) {
  const std::string dir = (fs::path(::testing::TempDir()) / "train_parts_latent").string();
  std::mt19937 rng(5);
  constexpr double kJitter = 12.0;
  std::vector<AnnotatedObject> objects;
  std::vector<std::string> negatives;
  ASSERT_NO_FATAL_FAILURE(WriteTrainingSet(dir, 40, [](int) { return 1.0; }, &rng, &objects, &negatives, kJitter, false));
  for (AnnotatedObject& o : objects) o.parts.clear();  // boxes only
  PartTrainOptions opt;
  opt.root_cells = 6;
  opt.part_cells = 3;
  opt.latent_parts = 2;
  // The placement rounds alone: the joint SVM's rounds, fitted to 40
  // objects whose box the image does not show, box fewer of them (9-12 of
  // 12 over seeds 1-7); they are measured on faces in the data tests.
  opt.latent_joint_rounds = 0;
  opt.threads = 2;
  PartTrainReport report;
  StatusOr<PartModel> model = TrainPartModel(objects, negatives, opt, &report);
  ASSERT_TRUE(model.ok()) << model.status().message();
  EXPECT_GE(report.objects, 30);
  int boxed = 0;
  std::vector<double> part_error, rest_error;
  for (int i = 0; i < 12; ++i) {
    Box truth;
    std::vector<Eigen::Vector2d> blobs;
    const std::string path = dir + "/test" + std::to_string(i) + ".png";
    ASSERT_TRUE(cv::imwrite(path, testing::SyntheticObjectImage(&rng, true, &truth, &blobs, 1.0, kJitter, false)));
    StatusOr<Image> im = ReadImage(path);
    ASSERT_TRUE(im.ok());
    DetectOptions dop;
    dop.use_model_threshold = false;
    dop.threshold = -1e9;
    const std::vector<Detection> d = DetectParts(*model, *im, dop);
    ASSERT_FALSE(d.empty());
    if (IoU(d[0].box, truth) < 0.5) continue;
    ++boxed;
    std::vector<Eigen::Vector2d> found;
    for (const PartPlacement& p : d[0].parts)
      found.emplace_back(0.5 * (p.box.x1 + p.box.x2), 0.5 * (p.box.y1 + p.box.y2));
    for (int b = 0; b < 2; ++b) {
      double nearest = 1e9;
      for (const Eigen::Vector2d& f : found) nearest = std::min(nearest, (f - blobs[static_cast<size_t>(b)]).norm());
      part_error.push_back(nearest);
      const Eigen::Vector2d rest(truth.x1 + (b + 1) / 3.0 * truth.width(), truth.y1 + 0.45 * truth.height());
      rest_error.push_back((rest - blobs[static_cast<size_t>(b)]).norm());
    }
  }
  std::sort(part_error.begin(), part_error.end());
  std::sort(rest_error.begin(), rest_error.end());
  ASSERT_FALSE(part_error.empty());
  const double part_median = part_error[part_error.size() / 2], rest_median = rest_error[rest_error.size() / 2];
  std::printf("latent parts: %d of 12 plates boxed; blob to part median %.2f px, to its rest place %.2f px\n", boxed,
              part_median, rest_median);
  // Measured: 12 of 12; 2.48 px against 4.61 (seeds 1-4, 6 and 7 instead of
  // 5: 11-12 boxed, ratios 0.28-0.66).
  EXPECT_GE(boxed, 10);
  EXPECT_LT(part_median, 0.75 * rest_median);
  // Latent parts form a star, and fit in the root at twice its resolution.
  opt.parents = {-1, 0};
  EXPECT_EQ(TrainPartModel(objects, negatives, opt, nullptr).status().code(), StatusCode::kInvalidArgument);
  opt.parents.clear();
  opt.part_cells = 13;
  const Status too_big = TrainPartModel(objects, negatives, opt, nullptr).status();
  EXPECT_EQ(too_big.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(too_big.message().find("part_cells 13 exceeds the root filter"), std::string::npos) << too_big.message();
}

}  // namespace
}  // namespace percept::recognition2d
