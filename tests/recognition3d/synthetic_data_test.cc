// Synthetic scenes with exact truth (MakeSyntheticScene): 1-5 Stanford
// bunnies (../shared/datasets/3d/bunny/bun_zipper.ply) at random poses on a
// table, 30% occluded, with noise at 0.5% of the diameter -- the issue's
// setting. Recall and precision of the local pipeline over the scenes.
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "percept/cloud/io.h"
#include "percept/cloud/registration.h"
#include "percept/recognition3d/recognizer.h"
#include "percept/recognition3d/synthetic.h"

namespace percept::recognition3d {
namespace {

const std::string kBunny = std::string(PERCEPT_SHARED_DATASETS) + "/3d/bunny/bun_zipper.ply";

struct Counts {
  size_t objects = 0, found = 0, detections = 0, correct = 0;
  double Recall() const { return objects ? static_cast<double>(found) / objects : 0.0; }
  // `if_none` when nothing was detected.
  double Precision(double if_none) const {
    return detections ? static_cast<double>(correct) / detections : if_none;
  }
};

// The bunny mesh and its dense sampling, from which the scenes are rendered;
// false (the failure reported) when the mesh cannot be read.
struct BunnyData {
  cloud::Mesh mesh;
  PointSet dense;
};
bool LoadBunny(BunnyData* bunny) {
  auto mesh = cloud::ReadMesh(kBunny);
  EXPECT_TRUE(mesh.ok()) << mesh.status().ToString();
  if (!mesh.ok()) return false;
  bunny->mesh = std::move(mesh).value();
  bunny->dense = cloud::SampleMesh(bunny->mesh, 300000, 2);
  return true;
}

// The tests' model: 60000 points of the mesh.
StatusOr<Model> BunnyModel(const BunnyData& bunny, const ModelOptions& options) {
  return BuildModel("bunny", cloud::SampleMesh(bunny.mesh, 60000, 1), options);
}

Counts RunScenes(const Model& model, const PointSet& dense, int scenes, double occlusion,
                 double noise, const char* what, RecognitionOptions ro = {}) {
  Counts c;
  for (int s = 0; s < scenes; ++s) {
    SyntheticSceneOptions so;
    so.occlusion = occlusion;
    so.noise = noise;
    so.seed = 100 + static_cast<uint64_t>(s);
    auto scene = MakeSyntheticScene({dense}, {model.diameter}, so);
    EXPECT_TRUE(scene.ok()) << scene.status().ToString();
    if (!scene.ok()) return c;
    ro.seed = static_cast<uint64_t>(s);
    auto result = Recognize(scene->cloud, {model}, ro);
    EXPECT_TRUE(result.ok()) << result.status().ToString();
    if (!result.ok()) return c;
    size_t found = 0;
    std::vector<char> used(result->detections.size(), 0);
    for (const SyntheticObject& o : scene->objects) {
      for (size_t d = 0; d < result->detections.size(); ++d) {
        if (!used[d] &&
            IsCorrectPose(result->detections[d].pose, o.pose, model.diameter, model.centroid)) {
          used[d] = 1;
          ++found;
          break;
        }
      }
    }
    std::printf("%s scene %d: %zu objects (%zu points, %.2f s), %zu found, %zu detections\n",
                what, s, scene->objects.size(), scene->cloud.size(),
                result->time_s, found, result->detections.size());
    c.objects += scene->objects.size();
    c.found += found;
    c.correct += found;
    c.detections += result->detections.size();
  }
  return c;
}

TEST(SyntheticScenes, LocalShotRecallAndPrecision) {
  if (!std::filesystem::exists(kBunny)) GTEST_SKIP() << "shared dataset not found: " << kBunny;
  BunnyData bunny;
  ASSERT_TRUE(LoadBunny(&bunny));
  auto model = BunnyModel(bunny, ModelOptions());
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  const Counts c = RunScenes(*model, bunny.dense, 8, 0.3, 0.005, "shot");
  const double recall = c.Recall(), precision = c.Precision(0.0);
  std::printf("SHOT: recall %.3f (%zu / %zu), precision %.3f (%zu / %zu)\n", recall, c.found,
              c.objects, precision, c.correct, c.detections);
  EXPECT_GE(recall, 0.9);
  EXPECT_GE(precision, 0.9);
}

// SHOT with Hough voting in its local reference frames instead of geometric
// consistency, on the same 8 scenes as LocalShotRecallAndPrecision.
TEST(SyntheticScenes, LocalShotWithHoughGrouping) {
  if (!std::filesystem::exists(kBunny)) GTEST_SKIP() << "shared dataset not found: " << kBunny;
  BunnyData bunny;
  ASSERT_TRUE(LoadBunny(&bunny));
  auto model = BunnyModel(bunny, ModelOptions());
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  RecognitionOptions ro;
  ro.grouping = RecognitionOptions::Grouping::kHough;
  const Counts c = RunScenes(*model, bunny.dense, 8, 0.3, 0.005, "shot+hough", ro);
  const double recall = c.Recall(), precision = c.Precision(0.0);
  std::printf("SHOT + Hough: recall %.3f (%zu / %zu), precision %.3f (%zu / %zu)\n", recall,
              c.found, c.objects, precision, c.correct, c.detections);
  // Measured 2026-12-23: 0.846 (22 / 26) at precision 1.000 (consistency
  // grouping: 0.962).
  EXPECT_GE(recall, 0.75);
  EXPECT_GE(precision, 0.9);
}

// The other descriptors on the same kind of scenes (4 of them), reported
// for the comparison the issue asks for (Alexandre 2012's kind); the issue's
// recall goal is SHOT's, so these assert only that nothing wrong is kept.
TEST(SyntheticScenes, FpfhAndSpinImagesForComparison) {
  if (!std::filesystem::exists(kBunny)) GTEST_SKIP() << "shared dataset not found: " << kBunny;
  BunnyData bunny;
  ASSERT_TRUE(LoadBunny(&bunny));
  for (DescriptorType type : {DescriptorType::kFpfh, DescriptorType::kSpin}) {
    ModelOptions mo;
    mo.descriptor = type;
    auto model = BunnyModel(bunny, mo);
    ASSERT_TRUE(model.ok()) << model.status().ToString();
    const Counts c = RunScenes(*model, bunny.dense, 4, 0.3, 0.005, DescriptorTypeName(type));
    const double recall = c.Recall(), precision = c.Precision(1.0);
    std::printf("%s: recall %.3f (%zu / %zu), precision %.3f (%zu / %zu)\n",
                DescriptorTypeName(type), recall, c.found, c.objects, precision, c.correct,
                c.detections);
    EXPECT_GE(precision, 0.9) << DescriptorTypeName(type);
  }
}

// The global strategy (segmentation first: TableTop clusters, VFH, ESF or CVFH against
// 42 views rendered around the model, poses from the 8 nearest views, ICP
// of each cluster onto the model) on the same kind of scenes, without
// occlusion and with the 30%. Global descriptors describe the whole
// visible object, so occlusion changes them: the comparison the course
// cites (Alexandre 2012) and why the local strategy is the default. CVFH
// describes each smooth region on its own (Aldoma et al. 2011), which
// occlusion changes less.
TEST(SyntheticScenes, GlobalVfhEsfAndCvfhWithAndWithoutOcclusion) {
  if (!std::filesystem::exists(kBunny)) GTEST_SKIP() << "shared dataset not found: " << kBunny;
  BunnyData bunny;
  ASSERT_TRUE(LoadBunny(&bunny));
  auto model = BunnyModel(bunny, ModelOptions());
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  RecognitionOptions ro;
  ro.strategy = RecognitionOptions::Strategy::kGlobal;
  for (const GlobalDescriptorType type :
       {GlobalDescriptorType::kVfh, GlobalDescriptorType::kEsf, GlobalDescriptorType::kCvfh}) {
    ASSERT_TRUE(BuildModelViews(&*model, ViewOptions(), type).ok());
    EXPECT_EQ(model->views.size(), 42u);
    std::printf("%s: %ld descriptors for %zu views\n", GlobalDescriptorTypeName(type),
                static_cast<long>(model->view_descriptors.cols()), model->views.size());
    const char* name = GlobalDescriptorTypeName(type);
    for (const double occlusion : {0.0, 0.3}) {
      const Counts c =
          RunScenes(*model, bunny.dense, occlusion > 0 ? 4 : 8, occlusion, 0.005, name, ro);
      const double recall = c.Recall(), precision = c.Precision(1.0);
      std::printf("%s (global), occlusion %.1f: recall %.3f (%zu / %zu), precision %.3f (%zu / %zu)\n",
                  name, occlusion, recall, c.found, c.objects, precision, c.correct, c.detections);
      // Whatever it finds is right, occluded or not (ESF: measured 0.909, one
      // wrong detection in 11, asserted with room for one more).
      EXPECT_GE(precision, type == GlobalDescriptorType::kVfh ? 0.9 : 0.8) << name << " " << occlusion;
      // Measured 2026-12-23, VFH: 0.885 (23 / 26) without occlusion, 0.077
      // (1 / 13) with 30%; ESF (rotation invariant, so the view it picks
      // says less about the pose): 0.385 (10 / 26) and 0.077 on 8 and 4
      // scenes. CVFH (about 3 smooth regions per view, poses also from the
      // matched regions): 0.923 (24 / 26) and 0.615 (8 / 13): a region the
      // occlusion leaves whole is still described as in the view.
      if (occlusion == 0 && type == GlobalDescriptorType::kVfh) {
        EXPECT_GE(recall, 0.7);
      }
      if (type == GlobalDescriptorType::kCvfh) {
        EXPECT_GE(recall, occlusion == 0 ? 0.8 : 0.4);
      }
    }
  }
}

}  // namespace
}  // namespace percept::recognition3d
