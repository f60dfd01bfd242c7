// TableTop segmentation on mOSD scenes (../shared/datasets/3d/pcl-data/
// segmentation/mOSD/test), scored at the object level against the per-point
// labels: a predicted object matches a ground-truth object when their
// intersection over union is >= 0.5; precision = matched predictions /
// predictions, recall = matched ground-truth objects / ground-truth objects.
#include <filesystem>
#include <iostream>
#include <map>
#include <set>

#include <gtest/gtest.h>

#include "percept/cloud/io.h"
#include "percept/cloud/segment.h"

namespace percept::cloud {
namespace {

const std::string kDir = std::string(PERCEPT_SHARED_DATASETS) + "/3d/pcl-data/segmentation/mOSD/test";

// OSD-style object ids: 0 invalid, 1 table (labels 1-9), k >= 2 for labels
// 10k..10k+9 (the README's recipe).
int ObjectOf(int label) { return label == 0 ? 0 : label < 10 ? 1 : label / 10; }

struct Score {
  size_t predicted = 0, truth = 0, matched_predictions = 0, matched_truth = 0;
};

Score Evaluate(const PointSet& cloud, const Segmentation& seg, size_t min_truth_points) {
  std::map<int, size_t> truth_size;
  for (Eigen::Index i = 0; i < cloud.labels.size(); ++i) ++truth_size[ObjectOf(cloud.labels(i))];
  Score s;
  std::set<int> truth_objects;
  for (const auto& [obj, n] : truth_size) {
    if (obj >= 2 && n >= min_truth_points) truth_objects.insert(obj);
  }
  s.truth = truth_objects.size();
  s.predicted = seg.objects.size();
  std::set<int> matched;
  for (const auto& pred : seg.objects) {
    std::map<int, size_t> overlap;
    for (int i : pred) ++overlap[ObjectOf(cloud.labels(i))];
    for (const auto& [obj, inter] : overlap) {
      if (!truth_objects.count(obj)) continue;
      const double iou = static_cast<double>(inter) /
                         static_cast<double>(pred.size() + truth_size[obj] - inter);
      if (iou >= 0.5) {
        ++s.matched_predictions;
        matched.insert(obj);
        break;
      }
    }
  }
  s.matched_truth = matched.size();
  return s;
}

TEST(SegmentData, TableTopOnMosdScenes) {
  if (!std::filesystem::exists(kDir + "/test0.pcd")) GTEST_SKIP() << "no " << kDir << " (shared dataset absent)";
  Score total;
  for (const char* name : {"test0", "test20", "test26", "test35", "test45", "test58"}) {
    StatusOr<PointSet> cloud = ReadCloud(kDir + "/" + name + ".pcd");
    ASSERT_TRUE(cloud.ok()) << cloud.status().message();
    ASSERT_TRUE(cloud->HasLabels()) << name;
    TableTopOptions o;
    o.plane.distance = 0.01;
    o.clusters.tolerance = 0.01;
    o.clusters.min_size = 200;
    o.min_height = 0.01;
    StatusOr<Segmentation> seg = TableTop(*cloud, o);
    ASSERT_TRUE(seg.ok()) << name << ": " << seg.status().message();
    const Score s = Evaluate(*cloud, *seg, 200);
    std::cout << name << ": " << cloud->size() << " points, " << s.predicted << " predicted, "
              << s.truth << " true objects; precision " << s.matched_predictions << "/"
              << s.predicted << ", recall " << s.matched_truth << "/" << s.truth << "\n";
    total.predicted += s.predicted;
    total.truth += s.truth;
    total.matched_predictions += s.matched_predictions;
    total.matched_truth += s.matched_truth;
  }
  const double precision = static_cast<double>(total.matched_predictions) / std::max<size_t>(1, total.predicted);
  const double recall = static_cast<double>(total.matched_truth) / std::max<size_t>(1, total.truth);
  std::cout << "mOSD TableTop: precision " << precision << ", recall " << recall << "\n";
  // Measured 2026-12-13: precision 21/23 = 0.91, recall 21/33 = 0.64. Recall is
  // bounded by the recipe itself: stacked and touching objects (test20,
  // test45, test58) form one Euclidean cluster.
  EXPECT_GE(precision, 0.85);
  EXPECT_GE(recall, 0.55);
}

}  // namespace
}  // namespace percept::cloud
