// `percept train-parts` then `percept detect-parts`: on synthetic objects
// annotated by NAME.parts files, and on a small subset of the shared data
// (skipped when ../shared/datasets is absent): a face part model from 120
// HELEN crops against the Middlebury temple views as negatives finds the
// annotated faces of AFW photos; bad folders and config keys exit 2.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "integration/run_util.h"
#include "percept/core/colmap_io.h"
#include "percept/core/reconstruction.h"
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

// Trains the synthetic plate model (40 annotated objects, one malformed
// annotation, 6 negatives) in `dir`; returns the CLI's result. With
// `boxes_only` the .parts files hold their boxes alone, and the model gets
// two latent parts.
testing::Result TrainPlateModel(const std::string& dir, const std::string& model, bool boxes_only = false) {
  const std::string train = dir + "/train", neg = dir + "/negatives";
  for (const std::string& d : {train, neg}) fs::create_directories(d);
  std::mt19937 rng(21);
  recognition2d::Box box;
  std::vector<Eigen::Vector2d> parts;
  for (int i = 0; i < 40; ++i) {
    const std::string stem = train + "/obj" + std::to_string(i);
    cv::imwrite(stem + ".png", recognition2d::testing::SyntheticObjectImage(&rng, true, &box, &parts));
    std::ofstream f(stem + ".parts");
    f << "box " << box.x1 << " " << box.y1 << " " << box.x2 << " " << box.y2 << "\n";
    if (!boxes_only)
      f << "left_blob " << parts[0].x() << " " << parts[0].y() << "\nright_blob " << parts[1].x() << " "
        << parts[1].y() << "\n";
  }
  std::ofstream(train + "/obj40.parts") << "box 1 1 0 0\n";  // malformed: skipped and counted
  cv::imwrite(train + "/obj40.png", recognition2d::testing::SyntheticObjectImage(&rng, true, &box, &parts));
  for (int i = 0; i < 6; ++i)
    cv::imwrite(neg + "/n" + std::to_string(i) + ".png",
                recognition2d::testing::SyntheticObjectImage(&rng, false, &box, &parts));
  std::ofstream(dir + "/train.yaml") << "root_cells: 5\npart_cells: 3\nname: plate\n"
                                    << (boxes_only ? "latent_parts: 2\n" : "");
  return RunPercept({"train-parts", "--images", train, "--negatives", neg, "--out", model, "--config",
                     dir + "/train.yaml", "--threads", "2"});
}

// How many of 4 new plates `detect-parts` boxes (IoU >= 0.5) with `model`.
void CountFoundPlates(const std::string& dir, const std::string& model, int* right) {
  const std::string test = dir + "/test";
  fs::create_directories(test);
  std::mt19937 rng(22);
  recognition2d::Box box;
  std::vector<Eigen::Vector2d> parts;
  std::vector<recognition2d::Box> truth;
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(cv::imwrite(test + "/t" + std::to_string(i) + ".png",
                            recognition2d::testing::SyntheticObjectImage(&rng, true, &box, &parts)));
    truth.push_back(box);
  }
  const auto r = RunPercept({"detect-parts", "--model", model, "--images", test, "--out", dir + "/d.json", "--max-detections", "1"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream f(dir + "/d.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  *right = 0;
  for (const auto& im : j["images"]) {
    const size_t k = static_cast<size_t>(im["name"].get<std::string>()[1] - '0');
    ASSERT_LT(k, truth.size());
    if (im["detections"].empty()) continue;
    const auto& b = im["detections"][0]["box"];
    if (recognition2d::IoU({b[0], b[1], b[2], b[3]}, truth[k]) >= 0.5) ++*right;
  }
}

TEST(TrainPartsCli, TrainsFromPartFilesAndFindsNewObjects) {
  const std::string dir = FreshDir("parts_files");
  const std::string model = dir + "/plate.json";
  auto r = TrainPlateModel(dir, model);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("40 annotated objects"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("1 skipped"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("obj40.parts:1:1: the box needs X2 > X1"), std::string::npos) << r.err;
  StatusOr<recognition2d::PartModel> m = recognition2d::ReadPartModel(model);
  ASSERT_TRUE(m.ok()) << m.status().message();
  EXPECT_EQ(m->name, "plate");
  ASSERT_EQ(m->components[0].parts.size(), 2u);
  EXPECT_EQ(m->components[0].parts[1].name, "right_blob");
  int right = 0;
  ASSERT_NO_FATAL_FAILURE(CountFoundPlates(dir, model, &right));
  EXPECT_EQ(right, 4);
}

// Boxes alone: without latent_parts a box-only file is malformed, with it the
// model places its own parts.
TEST(TrainPartsCli, TrainsFromBoxesAloneWithLatentParts) {
  const std::string dir = FreshDir("boxes_only");
  const std::string model = dir + "/plate.json";
  auto r = TrainPlateModel(dir, model, true);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("40 annotated objects"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("2 parts at twice its resolution"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("latent round 2"), std::string::npos) << r.err;
  StatusOr<recognition2d::PartModel> m = recognition2d::ReadPartModel(model);
  ASSERT_TRUE(m.ok()) << m.status().message();
  ASSERT_EQ(m->components[0].parts.size(), 2u);
  EXPECT_EQ(m->components[0].parts[1].name, "part1");
  int right = 0;
  ASSERT_NO_FATAL_FAILURE(CountFoundPlates(dir, model, &right));
  EXPECT_EQ(right, 4);
  std::ofstream(dir + "/plain.yaml") << "root_cells: 5\npart_cells: 3\n";
  r = RunPercept({"train-parts", "--images", dir + "/train", "--negatives", dir + "/negatives", "--out",
                  dir + "/m.json", "--config", dir + "/plain.yaml"});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("obj0.parts: no part lines after the box"), std::string::npos) << r.err;
}

// Three views of two plates side by side on the world plane z = 0 (rendered
// by the plane's homography), with their cameras as a COLMAP model:
// detect_parts_2d groups each plate's detections across the views and lifts
// both plates' blobs into 3D where they lie on the plane.
TEST(TrainPartsCli, LiftsEveryObjectIntoThreeDWithAReconstruction) {
  const std::string dir = FreshDir("lift");
  const std::string model = dir + "/plate.json";
  auto r = TrainPlateModel(dir, model);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::mt19937 rng(5);
  recognition2d::Box box;
  std::vector<Eigen::Vector2d> blobs, more;
  const cv::Mat left = recognition2d::testing::SyntheticObjectImage(&rng, true, &box, &blobs);
  const cv::Mat right = recognition2d::testing::SyntheticObjectImage(&rng, true, &box, &more);
  for (const Eigen::Vector2d& b : more) blobs.push_back(b + Eigen::Vector2d(left.cols, 0));
  cv::Mat texture;
  cv::hconcat(left, right, texture);
  const double s = 0.005;  // metres per texture pixel: texture pixel (u, v) is world (s u, s v, 0)
  const std::string views = dir + "/views", sparse = dir + "/sparse";
  fs::create_directories(views);
  fs::create_directories(sparse);
  Reconstruction rec;
  Camera cam;
  cam.id = CameraId(1);
  cam.model = CameraModelId::kPinhole;
  cam.width = 800;
  cam.height = 400;
  cam.params = {400, 400, 400, 200};
  rec.cameras().Insert(cam.id, cam);
  const Eigen::Vector3d target(s * 160, s * 80, 0);
  const double xs[] = {-0.35, 0.0, 0.3};
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d centre = target + Eigen::Vector3d(xs[i], 0.1 * (i - 1), -1.0);
    const Eigen::Vector3d z = (target - centre).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Matrix3d rot;  // rows: camera axes in world coordinates
    rot.row(0) = x.transpose();
    rot.row(1) = y.transpose();
    rot.row(2) = z.transpose();
    Image im;
    im.id = ImageId(static_cast<uint32_t>(i + 1));
    im.camera_id = cam.id;
    im.name = "v" + std::to_string(i) + ".png";
    im.cam_from_world = Rigid3(Eigen::Quaterniond(rot), -(rot * centre));
    rec.images().Insert(im.id, im);
    // Texture (OpenCV pixel centres) -> image (COLMAP centres minus 0.5).
    Eigen::Matrix3d k;
    k << 400, 0, 400, 0, 400, 200, 0, 0, 1;
    Eigen::Matrix3d rt;
    rt.col(0) = rot.col(0) * s;
    rt.col(1) = rot.col(1) * s;
    rt.col(2) = im.cam_from_world.translation;
    Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
    shift(0, 2) = shift(1, 2) = -0.5;
    const Eigen::Matrix3d h = shift * k * rt;
    cv::Mat hm(3, 3, CV_64F);
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) hm.at<double>(a, b) = h(a, b);
    cv::Mat out;
    cv::warpPerspective(texture, out, hm, cv::Size(800, 400), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                        cv::Scalar::all(100));
    ASSERT_TRUE(cv::imwrite(views + "/" + im.name, out));
  }
  ASSERT_TRUE(WriteColmapModel(rec, sparse, ColmapFormat::kBinary).ok());
  const std::string config = dir + "/lift.yaml";
  std::ofstream(config) << "version: 1\nworkspace: " << dir << "/ws\nstages:\n"
                        << "  - import_model: {path: " << sparse << "}\n"
                        << "  - import_images: {path: " << views << "}\n"
                        << "  - detect_parts_2d: {model: " << model << ", max_detections: 4}\n";
  r = RunPercept({"run", config});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream f(dir + "/ws/detect_parts_2d/detections.json");
  ASSERT_TRUE(f.good());
  const nlohmann::json j = nlohmann::json::parse(f);
  ASSERT_TRUE(j.contains("parts_3d")) << j.dump(1);
  // Every lifted blob against the nearest true blob; both plates' two blobs
  // must be there, each from one object whose views agree.
  std::map<int, std::map<std::string, Eigen::Vector3d>> objects;
  for (const auto& p : j["parts_3d"])
    objects[p["object"].get<int>()][p["part"].get<std::string>()] =
        Eigen::Vector3d(p["xyz"][0].get<double>(), p["xyz"][1].get<double>(), p["xyz"][2].get<double>());
  std::vector<int> found(blobs.size(), 0);
  for (const auto& [id, parts] : objects) {
    for (const char* name : {"left_blob", "right_blob"}) {
      if (!parts.count(name)) continue;
      const Eigen::Vector3d got = parts.at(name);
      size_t nearest = 0;
      double best = 1e9;
      for (size_t b = 0; b < blobs.size(); ++b) {
        const double d = (got - Eigen::Vector3d(s * blobs[b].x(), s * blobs[b].y(), 0)).norm();
        if (d < best) best = d, nearest = b;
      }
      std::printf("object %d %s: lifted %.4f %.4f %.4f, nearest true blob %zu at %.1f mm\n", id, name, got.x(),
                  got.y(), got.z(), nearest, 1000 * best);
      // Part boxes are quantised to the cells of the part level, and each
      // view's may be a cell off: with the plate's root 5 cells over about
      // 128 image pixels, a part cell spans about 13 px, 32 mm on the plane.
      // So the lifted centres land within 45 mm, 1.4 part cells (measured
      // 6.6-37 mm); a plate's blobs are about 100 mm apart, the two plates
      // 800 mm.
      EXPECT_LT(best, 0.045) << "object " << id << " " << name;
      // The left blob of a plate is blob 0 or 2, its right blob 1 or 3.
      EXPECT_EQ(nearest % 2, std::string(name) == "left_blob" ? 0u : 1u) << "object " << id << " " << name;
      ++found[nearest];
    }
  }
  EXPECT_EQ(objects.size(), 2u) << j["parts_3d"].dump(1);
  for (size_t b = 0; b < blobs.size(); ++b) EXPECT_EQ(found[b], 1) << "blob " << b << "\n" << j["parts_3d"].dump(1);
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
  std::ofstream(dir + "/bad.yaml") << "name: plate\ncomponents: 0\n";
  r = RunPercept({"train-parts", "--images", dir, "--negatives", dir, "--out", dir + "/m.json", "--config",
                  dir + "/bad.yaml"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(dir + "/bad.yaml:2:1: components: expected 1 to 16"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/m.json"));
}

}  // namespace
}  // namespace percept
