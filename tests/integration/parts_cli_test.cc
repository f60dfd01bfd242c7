// `percept detect-parts` and the detect_parts_2d stage through the CLI: a
// template model made from a drawn pattern, found where the test pasted it
// (exact ground truth) in 8-bit grey, 8-bit colour and 16-bit images; an image
// smaller than the model; corrupt and missing models.
#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "integration/run_util.h"
#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/hog.h"
#include "percept/recognition2d/part_model.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using testing::RunPercept;
namespace r2d = recognition2d;

std::string FreshDir(const std::string& tag) {
  const std::string dir = (fs::path(::testing::TempDir()) / ("parts_" + tag)).lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// A 96x96 pattern of shapes on grey.
cv::Mat Pattern() {
  cv::Mat p(96, 96, CV_8UC3, cv::Scalar(128, 128, 128));
  cv::rectangle(p, {10, 12}, {50, 40}, cv::Scalar(20, 20, 20), cv::FILLED);
  cv::circle(p, {66, 62}, 20, cv::Scalar(240, 240, 240), cv::FILLED);
  cv::line(p, {8, 88}, {88, 50}, cv::Scalar(0, 0, 0), 4);
  cv::rectangle(p, {58, 8}, {86, 30}, cv::Scalar(200, 200, 200), 3);
  return p;
}

r2d::Image ToImage(const cv::Mat& m) {
  r2d::Image im;
  im.width = m.cols;
  im.height = m.rows;
  im.channels = m.channels();
  im.data.resize(static_cast<size_t>(m.total()) * m.channels());
  cv::Mat dst(m.rows, m.cols, CV_32FC(m.channels()), im.data.data());
  m.convertTo(dst, CV_32F);
  return im;
}

// A root-only model whose filter is the pattern's HOG less its mean.
r2d::PartModel TemplateModel() {
  r2d::PartModel m;
  m.name = "pattern";
  m.sbin = 8;
  m.interval = 5;
  m.threshold = 0.0;
  r2d::Component c;
  c.root = r2d::ComputeHog(ToImage(Pattern()), 8);
  double mean = 0;
  for (float v : c.root.data) mean += v;
  mean /= static_cast<double>(c.root.data.size());
  for (float& v : c.root.data) v -= static_cast<float>(mean);
  m.components.push_back(c);
  return m;
}

// Noise with the pattern pasted at (x0, y0).
cv::Mat Scene(int w, int h, int x0, int y0, unsigned seed) {
  cv::Mat s(h, w, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(s, cv::RNG::UNIFORM, 90, 170);
  cv::GaussianBlur(s, s, {5, 5}, 1.5);
  Pattern().copyTo(s(cv::Rect(x0, y0, 96, 96)));
  return s;
}

TEST(DetectPartsCli, FindsThePastedPatternInGreyColourAnd16BitImages) {
  const std::string dir = FreshDir("find");
  const std::string images = dir + "/images";
  fs::create_directories(images);
  const cv::Mat colour = Scene(320, 240, 136, 72, 1);
  ASSERT_TRUE(cv::imwrite(images + "/colour.png", colour));
  cv::Mat grey;
  cv::cvtColor(colour, grey, cv::COLOR_BGR2GRAY);
  ASSERT_TRUE(cv::imwrite(images + "/grey.png", grey));
  cv::Mat sixteen;
  colour.convertTo(sixteen, CV_16UC3, 257.0);
  ASSERT_TRUE(cv::imwrite(images + "/sixteen.png", sixteen));
  ASSERT_TRUE(cv::imwrite(images + "/tiny.png", colour(cv::Rect(0, 0, 60, 50))));
  const std::string model = dir + "/pattern.json";
  ASSERT_TRUE(r2d::WritePartModel(TemplateModel(), model).ok());

  const auto r = RunPercept({"detect-parts", "--model", model, "--images", images, "--out",
                             dir + "/detections.json", "--visualize", dir + "/vis", "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(dir + "/detections.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["images"].size(), 4u);
  // HOG cell k of the pattern covers pixels [(k + 1) 8, (k + 2) 8): the
  // filter's box starts one cell inside the pasted pattern.
  const r2d::Box truth{136 + 8, 72 + 8, 136 + 88, 72 + 88};
  for (const auto& im : j["images"]) {
    const std::string name = im["name"];
    if (name == "tiny.png") {
      EXPECT_TRUE(im["detections"].empty());
      EXPECT_NE(im["note"].get<std::string>().find("smaller than the model"), std::string::npos);
      continue;
    }
    ASSERT_FALSE(im["detections"].empty()) << name;
    const auto& b = im["detections"][0]["box"];
    const r2d::Box got{b[0], b[1], b[2], b[3]};
    EXPECT_GE(r2d::IoU(got, truth), 0.9) << name << " " << b.dump();
    EXPECT_TRUE(fs::exists(dir + "/vis/" + fs::path(name).stem().string() + ".png")) << name;
  }
  // The summary names the tiny image's problem.
  EXPECT_NE(r.out.find("tiny.png: 0 detections (smaller than the model"), std::string::npos) << r.out;
}

TEST(DetectPartsCli, CorruptAndMissingModelsGiveClearErrors) {
  const std::string dir = FreshDir("bad");
  const std::string images = dir + "/images";
  fs::create_directories(images);
  ASSERT_TRUE(cv::imwrite(images + "/a.png", Scene(200, 200, 40, 40, 2)));
  const std::string model = dir + "/pattern.json";
  ASSERT_TRUE(r2d::WritePartModel(TemplateModel(), model).ok());
  // Truncated: a runtime failure naming the file and the byte offset.
  std::string text;
  {
    std::ifstream f(model);
    text.assign(std::istreambuf_iterator<char>(f), {});
  }
  {
    std::ofstream f(model, std::ios::trunc);
    f << text.substr(0, text.size() / 3);
  }
  auto r = RunPercept({"detect-parts", "--model", model, "--images", images, "--out", dir + "/d.json"});
  EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
  EXPECT_NE(r.err.find(model), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("byte"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/d.json"));
  // Missing: a usage error.
  r = RunPercept({"detect-parts", "--model", dir + "/none.json", "--images", images, "--out", dir + "/d.json"});
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("none.json: no such file"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace percept
