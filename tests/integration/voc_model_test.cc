// scripts/voc_model_to_percept.py: voc-release5 (Felzenszwalb/Girshick DPM)
// .mat star-mixture models converted to percept's part-model JSON and run by
// `percept detect-parts`. The INRIA person model must detect what OpenCV
// contrib's import of the same model (inriaperson.xml) detects; the car and
// bicycle models find the objects of voc-release5's demo images; the person
// grammar model is refused. Skipped without /usr/bin/python3 + scipy or
// without the data sets.
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "integration/run_util.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using testing::RunPercept;

const char kPython[] = "/usr/bin/python3";

std::string Shared(const std::string& rel) { return std::string(PERCEPT_SHARED_DATASETS) + "/" + rel; }
std::string Script() { return std::string(PERCEPT_SOURCE_DIR) + "/scripts/voc_model_to_percept.py"; }
std::string VocDir() { return Shared("2d/voc-dpm-demo"); }
std::string OpenCvXml() { return Shared("2d/opencv-contrib-dpm-inriaperson/inriaperson.xml"); }

std::string FreshDir(const std::string& tag) {
  const std::string dir = (fs::path(::testing::TempDir()) / ("voc_" + tag)).lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// Runs argv (argv[0] a full path), capturing exit code and output.
testing::Result RunCommand(const std::vector<std::string>& args) {
  static int counter = 0;
  const std::string base = ::testing::TempDir() + "/voc_cmd_" + std::to_string(::getpid()) + "_" +
                           std::to_string(counter++);
  const std::string out = base + ".out", err = base + ".err";
  std::vector<std::string> a = args;
  std::vector<char*> argv;
  for (auto& s : a) argv.push_back(s.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = -1;
  testing::Result r;
  if (posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ) != 0) pid = -1;
  posix_spawn_file_actions_destroy(&fa);
  int status = 0;
  if (pid > 0 && waitpid(pid, &status, 0) == pid)
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = testing::Process::Slurp(out);
  r.err = testing::Process::Slurp(err);
  return r;
}

// Empty when the converter can run here, else why not.
std::string MissingPrerequisite() {
  if (!fs::exists(kPython)) return std::string(kPython) + " is absent";
  const testing::Result r = RunCommand({kPython, "-c", "import scipy.io"});
  if (r.exit_code != 0) return std::string(kPython) + " lacks scipy (apt-get install python3-scipy)";
  for (const std::string& p : {VocDir() + "/INRIA/inriaperson_final.mat", OpenCvXml(),
                               VocDir() + "/000061.jpg", Shared("2d/mmpose-coco-samples")}) {
    if (!fs::exists(p)) return p + " is absent";
  }
  return "";
}

#define SKIP_WITHOUT_PREREQUISITES()                            \
  do {                                                          \
    const std::string missing = MissingPrerequisite();          \
    if (!missing.empty()) GTEST_SKIP() << missing;              \
  } while (0)

// Converts `mat` (relative to voc-dpm-demo) to dir/out.json with `extra` options.
std::string Convert(const std::string& dir, const std::string& mat, const std::string& out,
                    const std::vector<std::string>& extra = {}) {
  std::vector<std::string> args = {kPython, Script()};
  args.insert(args.end(), extra.begin(), extra.end());
  const std::string json_path = dir + "/" + out;
  args.push_back(VocDir() + "/" + mat);
  args.push_back(json_path);
  const testing::Result r = RunCommand(args);
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  return json_path;
}

struct Det {
  double score;
  double box[4];
};
using Detections = std::map<std::string, std::vector<Det>>;  // per image, best first

Detections Detect(const std::string& model, const std::string& images, const std::string& out,
                  const std::vector<std::string>& extra = {}) {
  std::vector<std::string> args = {"detect-parts", "--model", model, "--images", images, "--out", out};
  args.insert(args.end(), extra.begin(), extra.end());
  const testing::Result r = RunPercept(args);
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  Detections d;
  std::ifstream in(out);
  if (!in) return d;
  const nlohmann::json j = nlohmann::json::parse(in);
  for (const auto& im : j["images"]) {
    auto& v = d[im["name"].get<std::string>()];
    for (const auto& e : im["detections"]) {
      Det x{e["score"].get<double>(), {}};
      for (int k = 0; k < 4; ++k) x.box[k] = e["box"][k].get<double>();
      v.push_back(x);
    }
  }
  return d;
}

double IoU(const double* a, const double* b) {
  const double ix = std::max(0.0, std::min(a[2], b[2]) - std::max(a[0], b[0]));
  const double iy = std::max(0.0, std::min(a[3], b[3]) - std::max(a[1], b[1]));
  const double inter = ix * iy;
  const double uni = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
  return uni > 0 ? inter / uni : 0.0;
}

std::string BoxText(const double* b) {
  std::ostringstream s;
  s << "[" << b[0] << ", " << b[1] << ", " << b[2] << ", " << b[3] << "]";
  return s.str();
}

// Every detection of `want` has one in `got` with IoU >= 0.9 and the score
// within `tol` after adding `score_shift`.
void ExpectCovered(const Detections& want, const Detections& got, double tol, const std::string& what) {
  for (const auto& [name, dets] : want) {
    const auto it = got.find(name);
    for (const Det& w : dets) {
      double best = 0;
      const Det* match = nullptr;
      if (it != got.end()) {
        for (const Det& g : it->second) {
          const double iou = IoU(w.box, g.box);
          if (iou > best) best = iou, match = &g;
        }
      }
      ASSERT_NE(match, nullptr) << what << ": " << name << ": nothing for " << BoxText(w.box);
      EXPECT_GE(best, 0.9) << what << ": " << name << " " << BoxText(w.box) << " vs " << BoxText(match->box);
      EXPECT_NEAR(match->score, w.score, tol) << what << ": " << name << " " << BoxText(w.box);
    }
  }
}

// 000061.jpg and the COCO person samples in one folder.
std::string PersonImages(const std::string& dir) {
  const std::string images = dir + "/images";
  fs::create_directories(images);
  fs::copy_file(VocDir() + "/000061.jpg", images + "/000061.jpg");
  for (const auto& e : fs::directory_iterator(Shared("2d/mmpose-coco-samples"))) {
    if (e.path().extension() == ".jpg") fs::copy_file(e.path(), images + "/" + e.path().filename().string());
  }
  return images;
}

// One image in its own folder.
std::string OneImage(const std::string& dir, const std::string& name) {
  const std::string images = dir + "/images_" + fs::path(name).stem().string();
  fs::create_directories(images);
  fs::copy_file(VocDir() + "/" + name, images + "/" + name);
  return images;
}

size_t Total(const Detections& d) {
  size_t n = 0;
  for (const auto& [name, v] : d) n += v.size();
  return n;
}

TEST(VocModel, InriaPersonDetectsWhatTheOpenCvImportDetects) {
  SKIP_WITHOUT_PREREQUISITES();
  const std::string dir = FreshDir("inria");
  const std::string images = PersonImages(dir);
  // OpenCV's conversion of this model keeps 5 levels per octave (the .mat has
  // 10) and copies the three location weights onto its octaves one to one;
  // the converter reproduces both on request.
  const std::string cv_json = Convert(dir, "INRIA/inriaperson_final.mat", "inria_cv.json",
                                      {"--interval", "5", "--opencv-octaves"});
  const std::vector<std::string> thr = {"--threshold", "-0.5"};
  const Detections xml = Detect(OpenCvXml(), images, dir + "/xml.json", thr);
  const Detections conv = Detect(cv_json, images, dir + "/conv.json", thr);
  ASSERT_EQ(xml.size(), 5u);
  ASSERT_GE(Total(xml), 4u);  // 000061 and three of the four COCO images
  EXPECT_EQ(Total(conv), Total(xml));
  ExpectCovered(xml, conv, 0.05, "xml -> converted");
  ExpectCovered(conv, xml, 0.05, "converted -> xml");
  ASSERT_FALSE(xml.at("000061.jpg").empty());

  // The faithful conversion (the default): voc-release5 computes the INRIA
  // model's pyramid with an extra 4x octave, so the root's first octave at
  // image resolution takes the third location weight (+0.191), not the
  // second (-0.191) as under OpenCV. The same person, 0.382 higher, and the
  // second person of voc-release5's demo above the model's threshold.
  const std::string json = Convert(dir, "INRIA/inriaperson_final.mat", "inria.json");
  const Detections faithful = Detect(json, OneImage(dir, "000061.jpg"), dir + "/faithful.json");
  const auto& f61 = faithful.at("000061.jpg");
  ASSERT_EQ(f61.size(), 2u);
  const Det& x61 = xml.at("000061.jpg")[0];
  EXPECT_GE(IoU(f61[0].box, x61.box), 0.9) << BoxText(f61[0].box) << " vs " << BoxText(x61.box);
  EXPECT_NEAR(f61[0].score - x61.score, 0.382, 0.05);

  // The extra octave itself: the root is 15 cells tall, so without it no
  // person under 15 x 8 = 120 px is found. With it, the faithful model finds
  // one of 91 px in 000000196141.jpg that is a COCO person (IoU >= 0.5).
  std::ifstream in(json);
  EXPECT_TRUE(nlohmann::json::parse(in).value("extra_octave", false));
  const Detections coco = Detect(json, images, dir + "/faithful_coco.json");
  std::ifstream gt_in(Shared("2d/mmpose-coco-samples/test_coco.json"));
  const nlohmann::json gt = nlohmann::json::parse(gt_in);
  std::map<int, std::string> names;
  for (const auto& im : gt.at("images")) names[im.at("id").get<int>()] = im.at("file_name").get<std::string>();
  int small_true = 0;
  for (const auto& a : gt.at("annotations")) {
    const std::vector<double> b = a.at("bbox").get<std::vector<double>>();
    const double person[4] = {b[0], b[1], b[0] + b[2], b[1] + b[3]};
    const auto it = coco.find(names.at(a.at("image_id").get<int>()));
    if (it == coco.end()) continue;
    for (const Det& d : it->second)
      if (d.box[3] - d.box[1] < 120 && IoU(d.box, person) >= 0.5) ++small_true;
  }
  EXPECT_EQ(small_true, 1);
}

TEST(VocModel, CarAndBicycleModelsFindTheDemoObjects) {
  SKIP_WITHOUT_PREREQUISITES();
  for (const char* f : {"VOC2007/car_final.mat", "VOC2007/bicycle_final.mat", "000034.jpg", "000084.jpg"}) {
    if (!fs::exists(VocDir() + "/" + f)) GTEST_SKIP() << VocDir() << "/" << f << " is absent";
  }
  const std::string dir = FreshDir("car_bicycle");
  // At the models' own thresholds, against boxes annotated by eye for this
  // test (no VOC annotations are in the shared data): the black hatchback at
  // the left of 000034 and the BMX bicycle of 000084; PASCAL's IoU >= 0.5.
  const Detections car = Detect(Convert(dir, "VOC2007/car_final.mat", "car.json"),
                                OneImage(dir, "000034.jpg"), dir + "/car_det.json");
  const auto& c = car.at("000034.jpg");
  ASSERT_FALSE(c.empty());
  const double car_box[4] = {20, 298, 168, 368};
  EXPECT_GE(IoU(c[0].box, car_box), 0.5) << BoxText(c[0].box);
  // The converter keeps voc-release5's box prediction (19 coefficients per
  // corner: root and 8 parts, x and y, and a constant; 6 components), which
  // --box-prediction applies: a box moved from the root's, still on the car.
  {
    std::ifstream in(dir + "/car.json");
    const nlohmann::json m = nlohmann::json::parse(in);
    ASSERT_EQ(m.at("components").size(), 6u);
    for (const auto& comp : m.at("components")) EXPECT_EQ(comp.at("box_regression").at("y2").size(), 19u);
  }
  const Detections car_pred = Detect(dir + "/car.json", OneImage(dir + "/pred", "000034.jpg"),
                                     dir + "/car_pred.json", {"--box-prediction"});
  const auto& cp = car_pred.at("000034.jpg");
  ASSERT_FALSE(cp.empty());
  EXPECT_NEAR(cp[0].score, c[0].score, 1e-9);
  EXPECT_LT(IoU(cp[0].box, c[0].box), 0.99) << BoxText(cp[0].box) << " vs " << BoxText(c[0].box);
  EXPECT_GE(IoU(cp[0].box, car_box), 0.5) << BoxText(cp[0].box);
  const Detections bike = Detect(Convert(dir, "VOC2007/bicycle_final.mat", "bicycle.json"),
                                 OneImage(dir, "000084.jpg"), dir + "/bicycle_det.json");
  const auto& b = bike.at("000084.jpg");
  ASSERT_EQ(b.size(), 1u);
  const double bike_box[4] = {261, 143, 381, 224};
  EXPECT_GE(IoU(b[0].box, bike_box), 0.5) << BoxText(b[0].box);
}

TEST(VocModel, GrammarModelIsRefused) {
  SKIP_WITHOUT_PREREQUISITES();
  const std::string mat = VocDir() + "/VOC2007/person_grammar_final.mat";
  if (!fs::exists(mat)) GTEST_SKIP() << mat << " is absent";
  const std::string dir = FreshDir("grammar");
  const testing::Result r = RunCommand({kPython, Script(), mat, dir + "/g.json"});
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
  EXPECT_NE(r.err.find(mat), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("not a voc-release5 star-mixture model"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("grammar"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/g.json"));
  // A file that is not a .mat at all: an input error, not a crash.
  std::ofstream(dir + "/bad.mat") << "not a mat file";
  const testing::Result bad = RunCommand({kPython, Script(), dir + "/bad.mat", dir + "/b.json"});
  EXPECT_EQ(bad.exit_code, 1) << bad.out << bad.err;
  EXPECT_NE(bad.err.find("bad.mat"), std::string::npos) << bad.err;
}

}  // namespace
}  // namespace percept
