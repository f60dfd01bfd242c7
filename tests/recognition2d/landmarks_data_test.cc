// Deformable landmark models trained on the HELEN crops (870 faces) and
// tested on the AFW crops (337 faces): m_e = mean point error / inter-ocular
// distance (outer eye corners 36, 45). Four configurations: c-CSM (the
// cascade), PSM (MRF only), an ASM-like baseline (independent search + PCA),
// and supervised descent (SDM: regression stages from the face box).
// ../shared/datasets/2d (skipped when absent).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "percept/recognition2d/landmarks.h"

namespace percept::recognition2d {
namespace {

namespace fs = std::filesystem;
const std::string kData = std::string(PERCEPT_SHARED_DATASETS) + "/2d";

std::vector<TrainingFace> Faces(const std::string& dir) {
  std::vector<TrainingFace> out;
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() == ".jpg") names.push_back(e.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  for (const std::string& n : names) {
    StatusOr<Shape> s = ReadPts(dir + "/" + n + ".pts", 68);
    if (!s.ok()) continue;
    out.push_back({dir + "/" + n + ".jpg", *s});
  }
  return out;
}

struct Errors {
  std::vector<double> me;
  int no_face = 0;
  double ms_per_face = 0;
  double Median() const {
    std::vector<double> v = me;
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    return v[v.size() / 2];
  }
  double Mean() const { return std::accumulate(me.begin(), me.end(), 0.0) / static_cast<double>(me.size()); }
  double Failures(double t) const {
    return static_cast<double>(std::count_if(me.begin(), me.end(), [&](double e) { return e > t; })) /
           static_cast<double>(me.size());
  }
};

Errors Evaluate(const LandmarkModel& model, const std::vector<TrainingFace>& test) {
  Errors e;
  const auto t0 = std::chrono::steady_clock::now();
  for (const TrainingFace& f : test) {
    StatusOr<Image> im = ReadImage(f.image_path);
    EXPECT_TRUE(im.ok());
    if (!im.ok()) continue;
    StatusOr<LandmarkResult> r = LocateLandmarks(model, *im, {});
    EXPECT_TRUE(r.ok()) << r.status().message();
    if (!r.ok()) continue;
    if (!r->face_found) ++e.no_face;
    e.me.push_back(NormalisedMeanError(r->shape, f.shape));
  }
  e.ms_per_face = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() /
                  static_cast<double>(test.size());
  return e;
}

// Measured 2026-12-13 (median m_e on the 337 AFW crops, trained on the 870
// HELEN crops): c-CSM 0.090, PSM 0.110, ASM-like 0.119; 2026-12-23: SDM
// 0.0445 with 7.7% of faces above 0.1; 2026-12-24, with Haar run on an
// area-averaged copy (68 faces not found instead of 83): SDM 0.0438 and
// 6.2%, c-CSM 0.0919, PSM 0.1091, ASM-like 0.1155; with regression folds
// 0.0434 and 3.6%, then with 2 local stages 0.0409 and 3.3%, then with their
// pull to the shape model 0.0398 and 3.3%. The margins below leave ~5-10%
// for thread scheduling and library versions, but for the goal
// (median 0.04), asserted as it stands.
TEST(Landmarks, RegressionBeatsCascadeWhichBeatsMrfOnlyAndAsmOnAfwCrops) {
  const std::string train_dir = kData + "/faces-helen-train-crops";
  const std::string test_dir = kData + "/faces-afw-crops";
  if (!fs::exists(train_dir) || !fs::exists(test_dir))
    GTEST_SKIP() << "shared datasets 2d/faces-helen-train-crops and faces-afw-crops are absent";
  if (DefaultFaceCascade().empty()) GTEST_SKIP() << "opencv-data (Haar face cascades) is not installed";
  const std::vector<TrainingFace> train = Faces(train_dir);
  const std::vector<TrainingFace> test = Faces(test_dir);
  ASSERT_EQ(train.size(), 870u);
  ASSERT_EQ(test.size(), 337u);
  std::map<LandmarkMethod, Errors> results;
  for (LandmarkMethod method :
       {LandmarkMethod::kRegression, LandmarkMethod::kCascade, LandmarkMethod::kPsm, LandmarkMethod::kAsm}) {
    LandmarkTrainOptions opt;
    opt.method = method;
    opt.threads = 2;
    const auto t0 = std::chrono::steady_clock::now();
    StatusOr<LandmarkModel> model = TrainLandmarks(train, opt);
    ASSERT_TRUE(model.ok()) << model.status().message();
    EXPECT_EQ(model->trained_faces, 870);
    const double train_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const Errors e = Evaluate(*model, test);
    ASSERT_EQ(e.me.size(), 337u);
    std::printf("%s: median m_e %.4f, mean %.4f, m_e > 0.1: %.1f%%, no face found %d, %.1f ms/face, trained in "
                "%.1f s\n",
                LandmarkMethodName(method), e.Median(), e.Mean(), 100 * e.Failures(0.1), e.no_face, e.ms_per_face,
                train_s);
    std::fflush(stdout);
    results[method] = e;
  }
  const Errors& sdm = results[LandmarkMethod::kRegression];
  // Measured 0.0398, mean 0.0502, 3.3% failures; without the local stages'
  // pull to the shape model 0.0409, mean 0.0534.
  EXPECT_LE(sdm.Median(), 0.040);  // the goal
  EXPECT_LT(sdm.Mean(), 0.053);
  EXPECT_LT(sdm.Failures(0.1), 0.05);
  EXPECT_LT(sdm.Median(), results[LandmarkMethod::kCascade].Median());
  const Errors& ccsm = results[LandmarkMethod::kCascade];
  EXPECT_LT(ccsm.Median(), 0.10);
  EXPECT_LT(ccsm.Failures(0.1), 0.50);  // measured 43%
  // The seed paper's finding: the cascade with the shape model beats the MRF alone.
  EXPECT_LT(ccsm.Median(), results[LandmarkMethod::kPsm].Median());
  EXPECT_LT(ccsm.Median(), results[LandmarkMethod::kAsm].Median());
  // Haar misses profile faces; those start from the crop protocol's box.
  EXPECT_LT(ccsm.no_face, 80);  // measured 68
}

}  // namespace
}  // namespace percept::recognition2d
