// `percept train-landmarks` and `percept landmarks` on a small subset of the
// shared face crops (skipped when ../shared/datasets/2d is absent): the file
// contracts (NAME.pts with 68 "x y" lines, summary.json), skipped training
// data counted, and configuration errors at file:line:col.
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "integration/run_util.h"
#include "percept/recognition2d/landmarks.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using testing::RunPercept;

const std::string kData = std::string(PERCEPT_SHARED_DATASETS) + "/2d";

std::string FreshDir(const std::string& tag) {
  const std::string dir = (fs::path(::testing::TempDir()) / ("landmarks_" + tag)).lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// The first `n` faces of a crop folder copied into `dir`.
void CopyFaces(const std::string& from, const std::string& dir, int n) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(from))
    if (e.path().extension() == ".jpg") names.push_back(e.path().stem().string());
  std::sort(names.begin(), names.end());
  for (int i = 0; i < n && i < static_cast<int>(names.size()); ++i) {
    fs::copy_file(from + "/" + names[i] + ".jpg", dir + "/" + names[i] + ".jpg");
    fs::copy_file(from + "/" + names[i] + ".pts", dir + "/" + names[i] + ".pts");
  }
}

int Lines(const std::string& path) {
  std::ifstream f(path);
  int n = 0;
  std::string line;
  while (std::getline(f, line)) ++n;
  return n;
}

TEST(LandmarksCli, TrainsThenWritesOnePtsFilePerImage) {
  if (!fs::exists(kData + "/faces-helen-train-crops") || !fs::exists(kData + "/faces-afw-crops"))
    GTEST_SKIP() << "shared datasets 2d/faces-*-crops are absent";
  if (recognition2d::DefaultFaceCascade().empty()) GTEST_SKIP() << "opencv-data is not installed";
  const std::string dir = FreshDir("train");
  const std::string train = dir + "/train";
  fs::create_directories(train);
  CopyFaces(kData + "/faces-helen-train-crops", train, 80);
  // An image without annotation, and an annotation outside its image.
  fs::copy_file(kData + "/faces-afw-crops/" + fs::directory_iterator(kData + "/faces-afw-crops")->path().filename().string(),
                train + "/zz_unannotated.jpg", fs::copy_options::overwrite_existing);
  {
    const std::string first = fs::path(*std::find_if(fs::directory_iterator(train), fs::directory_iterator(),
                                                     [](const fs::directory_entry& e) { return e.path().extension() == ".jpg"; }))
                                  .stem()
                                  .string();
    fs::copy_file(train + "/" + first + ".jpg", train + "/zz_outside.jpg");
    std::ofstream f(train + "/zz_outside.pts");
    for (int i = 0; i < 68; ++i) f << (i == 0 ? 900.0 : 100.0 + i) << " " << 120.0 << "\n";
  }
  const std::string config = dir + "/train.yaml";
  {
    std::ofstream f(config);
    f << "ridges: [1, 10]\nvalidation_faces: 30\n";  // the default method, sdm
  }
  const std::string model = dir + "/model.json";
  auto r = RunPercept({"train-landmarks", "--images", train, "--out", model, "--config", config, "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("81 annotated faces"), std::string::npos) << r.out;  // 80 + the outside one
  EXPECT_NE(r.out.find("1 skipped: missing or malformed .pts"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("trained on 80 faces (2 skipped)"), std::string::npos) << r.out;
  // The default sdm model: 3 global regression stages, then 2 local ones.
  EXPECT_NE(r.out.find("5 regression stage(s) (2 local)"), std::string::npos) << r.out;
  // Each local stage learns its pull to the shape model (shape_pull, on by default).
  EXPECT_NE(r.err.find("regression stage 4: pull to the shape model"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("zz_outside.jpg: landmark 0 lies outside the image"), std::string::npos) << r.err;

  const std::string test = dir + "/test";
  fs::create_directories(test);
  CopyFaces(kData + "/faces-afw-crops", test, 6);
  const std::string out = dir + "/out";
  r = RunPercept({"landmarks", "--model", model, "--images", test, "--out", out, "--visualize"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream sf(out + "/summary.json");
  const nlohmann::json summary = nlohmann::json::parse(sf);
  ASSERT_EQ(summary["images"].size(), 6u);
  double sum_me = 0;
  for (const auto& im : summary["images"]) {
    const std::string stem = fs::path(im["name"].get<std::string>()).stem().string();
    EXPECT_EQ(Lines(out + "/" + stem + ".pts"), 68) << stem;
    EXPECT_TRUE(fs::exists(out + "/" + stem + ".png")) << stem;
    EXPECT_TRUE(im.contains("flagged"));
    StatusOr<recognition2d::Shape> p = recognition2d::ReadPts(out + "/" + stem + ".pts", 68);
    StatusOr<recognition2d::Shape> g = recognition2d::ReadPts(test + "/" + stem + ".pts", 68);
    ASSERT_TRUE(p.ok() && g.ok());
    sum_me += recognition2d::NormalisedMeanError(*p, *g);
  }
  // A model from 80 faces still lands near the faces (the full model's median is below 0.1).
  EXPECT_LT(sum_me / 6, 0.25);
}

TEST(LandmarksCli, ConfigErrorsNameFileLineAndColumn) {
  const std::string dir = FreshDir("config");
  const std::string config = dir + "/bad.yaml";
  {
    std::ofstream f(config);
    f << "method: ccsm\nmetod: psm\n";
  }
  auto r = RunPercept({"train-landmarks", "--images", dir, "--out", dir + "/m.json", "--config", config});
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
  EXPECT_NE(r.err.find(config + ":2:1: unknown key 'metod'; did you mean 'method'?"), std::string::npos) << r.err;
  {
    std::ofstream f(config, std::ios::trunc);
    f << "method: snake\n";
  }
  r = RunPercept({"train-landmarks", "--images", dir, "--out", dir + "/m.json", "--config", config});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("expected ccsm, psm, asm or sdm"), std::string::npos) << r.err;
  {
    std::ofstream f(config, std::ios::trunc);
    f << "local_grid: 4\nlocal_cells: [8, 1]\n";
  }
  r = RunPercept({"train-landmarks", "--images", dir, "--out", dir + "/m.json", "--config", config});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(config + ":2:1: local_cells: expected 2 to 32 pixels per cell"), std::string::npos) << r.err;
  {
    std::ofstream f(config, std::ios::trunc);
    f << "shape_pull: maybe\n";
  }
  r = RunPercept({"train-landmarks", "--images", dir, "--out", dir + "/m.json", "--config", config});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(config + ":1:1: shape_pull:"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/m.json"));
  // A missing model for `landmarks`.
  r = RunPercept({"landmarks", "--model", dir + "/none.json", "--images", dir, "--out", dir + "/o"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("none.json: no such file"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace percept
