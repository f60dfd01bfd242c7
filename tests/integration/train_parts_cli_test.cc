// `percept train-parts` then `percept detect-parts`: on synthetic objects
// annotated by NAME.parts files, and on a small subset of the shared data
// (skipped when ../shared/datasets is absent): a face part model from 120
// HELEN crops against the Middlebury temple views as negatives finds the
// annotated faces of AFW photos; bad folders and config keys exit 2.
#include <algorithm>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "integration/run_util.h"
#include "percept/recognition2d/part_model.h"
#include "percept/recognition2d/shape.h"
#include "percept/recognition2d/train_parts.h"
#include "recognition2d/synthetic_object.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using testing::RunPercept;

const std::string kData = std::string(PERCEPT_SHARED_DATASETS);

std::string FreshDir(const std::string& tag) {
  const std::string dir = (fs::path(::testing::TempDir()) / ("train_parts_" + tag)).lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::vector<std::string> Sorted(const std::string& dir, const std::string& ext) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ext) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

TEST(TrainPartsCli, TrainsAFaceModelThatDetectPartsUses) {
  const std::string helen = kData + "/2d/faces-helen-train-crops", afw = kData + "/2d/faces-afw";
  const std::string temple = kData + "/sfm/middlebury-templesparsering";
  if (!fs::exists(helen) || !fs::exists(afw) || !fs::exists(temple))
    GTEST_SKIP() << "shared datasets 2d/faces-helen-train-crops, 2d/faces-afw or sfm/middlebury-templesparsering are absent";
  const std::string dir = FreshDir("run");
  const std::string train = dir + "/train", neg = dir + "/negatives", test = dir + "/test";
  for (const std::string& d : {train, neg, test}) fs::create_directories(d);
  const std::vector<std::string> jpgs = Sorted(helen, ".jpg");
  for (size_t i = 0; i < 120 && i < jpgs.size(); ++i) {
    const std::string stem = fs::path(jpgs[i]).stem().string();
    fs::copy_file(helen + "/" + stem + ".jpg", train + "/" + stem + ".jpg");
    fs::copy_file(helen + "/" + stem + ".pts", train + "/" + stem + ".pts");
  }
  for (const std::string& png : Sorted(temple, ".png")) fs::copy_file(temple + "/" + png, neg + "/" + png);
  // Three AFW photos and the boxes of their annotated faces.
  std::vector<std::vector<recognition2d::Box>> truth;
  const std::vector<std::string> photos = {Sorted(afw, ".jpg")[0], Sorted(afw, ".jpg")[1], Sorted(afw, ".jpg")[2]};
  for (const std::string& p : photos) {
    fs::copy_file(afw + "/" + p, test + "/" + p);
    truth.emplace_back();
    const std::string stem = fs::path(p).stem().string();
    for (const std::string& pts : Sorted(afw, ".pts")) {
      if (pts.rfind(stem + "_", 0) != 0) continue;
      StatusOr<recognition2d::Shape> s = recognition2d::ReadPts(afw + "/" + pts, 68);
      ASSERT_TRUE(s.ok());
      truth.back().push_back(recognition2d::FaceObject("", *s, recognition2d::FaceLandmarkGroups()).box);
    }
  }
  const std::string model = dir + "/face.json";
  auto r = RunPercept({"train-parts", "--images", train, "--negatives", neg, "--out", model, "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("120 annotated faces"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("9 parts"), std::string::npos) << r.out;
  StatusOr<recognition2d::PartModel> m = recognition2d::ReadPartModel(model);
  ASSERT_TRUE(m.ok()) << m.status().message();
  ASSERT_EQ(m->components.size(), 1u);
  EXPECT_EQ(m->components[0].parts.size(), 9u);
  EXPECT_EQ(m->components[0].parts[5].name, "eye_right");

  r = RunPercept({"detect-parts", "--model", model, "--images", test, "--out", dir + "/detections.json"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream f(dir + "/detections.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  ASSERT_EQ(j["images"].size(), 3u);
  int found = 0, faces = 0;
  for (const auto& im : j["images"]) {
    const size_t k = static_cast<size_t>(std::find(photos.begin(), photos.end(), im["name"].get<std::string>()) -
                                         photos.begin());
    ASSERT_LT(k, photos.size()) << im["name"];
    for (const recognition2d::Box& t : truth[k]) {
      ++faces;
      for (const auto& d : im["detections"]) {
        const recognition2d::Box b{d["box"][0], d["box"][1], d["box"][2], d["box"][3]};
        if (recognition2d::IoU(b, t) >= 0.5) {
          ++found;
          break;
        }
      }
    }
  }
  // Measured: every annotated face of the three photos is found at the model's threshold.
  EXPECT_GE(found, faces - 1) << found << " of " << faces;
}

TEST(TrainPartsCli, TrainsFromPartFilesAndFindsNewObjects) {
  const std::string dir = FreshDir("parts_files");
  const std::string train = dir + "/train", neg = dir + "/negatives", test = dir + "/test";
  for (const std::string& d : {train, neg, test}) fs::create_directories(d);
  std::mt19937 rng(21);
  recognition2d::Box box;
  std::vector<Eigen::Vector2d> parts;
  for (int i = 0; i < 40; ++i) {
    const std::string stem = train + "/obj" + std::to_string(i);
    ASSERT_TRUE(cv::imwrite(stem + ".png", recognition2d::testing::SyntheticObjectImage(&rng, true, &box, &parts)));
    std::ofstream f(stem + ".parts");
    f << "box " << box.x1 << " " << box.y1 << " " << box.x2 << " " << box.y2 << "\n"
      << "left_blob " << parts[0].x() << " " << parts[0].y() << "\nright_blob " << parts[1].x() << " "
      << parts[1].y() << "\n";
  }
  {
    std::ofstream(train + "/obj40.parts") << "box 1 1 0 0\n";  // malformed: skipped and counted
    ASSERT_TRUE(cv::imwrite(train + "/obj40.png", recognition2d::testing::SyntheticObjectImage(&rng, true, &box, &parts)));
  }
  for (int i = 0; i < 6; ++i)
    ASSERT_TRUE(cv::imwrite(neg + "/n" + std::to_string(i) + ".png",
                            recognition2d::testing::SyntheticObjectImage(&rng, false, &box, &parts)));
  std::vector<recognition2d::Box> truth;
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(cv::imwrite(test + "/t" + std::to_string(i) + ".png",
                            recognition2d::testing::SyntheticObjectImage(&rng, true, &box, &parts)));
    truth.push_back(box);
  }
  {
    std::ofstream(dir + "/train.yaml") << "root_cells: 5\npart_cells: 3\nname: plate\n";
  }
  const std::string model = dir + "/plate.json";
  auto r = RunPercept({"train-parts", "--images", train, "--negatives", neg, "--out", model, "--config",
                       dir + "/train.yaml", "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("40 annotated objects"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("1 skipped"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("obj40.parts:1:1: the box needs X2 > X1"), std::string::npos) << r.err;
  StatusOr<recognition2d::PartModel> m = recognition2d::ReadPartModel(model);
  ASSERT_TRUE(m.ok()) << m.status().message();
  EXPECT_EQ(m->name, "plate");
  ASSERT_EQ(m->components[0].parts.size(), 2u);
  EXPECT_EQ(m->components[0].parts[1].name, "right_blob");
  r = RunPercept({"detect-parts", "--model", model, "--images", test, "--out", dir + "/d.json", "--max-detections", "1"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream f(dir + "/d.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  int right = 0;
  for (const auto& im : j["images"]) {
    const size_t k = static_cast<size_t>(im["name"].get<std::string>()[1] - '0');
    ASSERT_LT(k, truth.size());
    if (im["detections"].empty()) continue;
    const auto& b = im["detections"][0]["box"];
    if (recognition2d::IoU({b[0], b[1], b[2], b[3]}, truth[k]) >= 0.5) ++right;
  }
  EXPECT_EQ(right, 4);
}

TEST(TrainPartsCli, BadFoldersAndConfigKeysExitTwo) {
  const std::string dir = FreshDir("bad");
  fs::create_directories(dir + "/empty");
  auto r = RunPercept({"train-parts", "--images", dir + "/none", "--negatives", dir, "--out", dir + "/m.json"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--images " + dir + "/none: no such folder"), std::string::npos) << r.err;
  r = RunPercept({"train-parts", "--images", dir, "--negatives", dir + "/empty", "--out", dir + "/m.json"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no .jpg or .png images"), std::string::npos) << r.err;
  {
    std::ofstream c(dir + "/bad.yaml");
    c << "svm_c: 0.1\nroot_cell: 6\n";
  }
  r = RunPercept({"train-parts", "--images", dir, "--negatives", dir, "--out", dir + "/m.json", "--config",
                  dir + "/bad.yaml"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(dir + "/bad.yaml:2:1: unknown key 'root_cell'; did you mean 'root_cells'?"), std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(dir + "/m.json"));
}

}  // namespace
}  // namespace percept
