// Ground extraction on the 15 ISPRS filter-test reference samples
// (../shared/datasets/3d/isprs-filtertest/labeled_pcd, label 0 ground,
// 1 object), with the default options: type I, type II and total errors as
// in Sithole and Vosselman (2004). The limits are what the defaults measured
// (listed beside each sample) plus a margin.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>

#include "percept/cloud/ground.h"
#include "percept/cloud/io.h"

namespace percept::cloud {
namespace {

const std::string kDir =
    std::string(PERCEPT_SHARED_DATASETS) + "/3d/isprs-filtertest/labeled_pcd";

struct Sample {
  const char* name;
  size_t points;
  double max_total;  // measured total error + margin
};

// Limits: 1.25 x the measured total error + 1 percentage point.
const Sample kSamples[] = {
    {"samp11", 38010, 0.133},  // measured I 8.48%, II 11.69%, total 9.85%
    {"samp12", 52119, 0.045},  // measured I 1.57%, II 4.03%, total 2.77%
    {"samp21", 12960, 0.038},  // measured I 0.68%, II 7.76%, total 2.25%
    {"samp22", 32706, 0.055},  // measured I 2.43%, II 6.25%, total 3.62%
    {"samp23", 25095, 0.076},  // measured I 5.26%, II 5.21%, total 5.24%
    {"samp24", 7492, 0.057},   // measured I 2.23%, II 7.68%, total 3.72%
    {"samp31", 28862, 0.044},  // measured I 0.15%, II 5.81%, total 2.76%
    {"samp41", 11231, 0.053},  // measured I 3.87%, II 3.07%, total 3.47%
    {"samp42", 42470, 0.048},  // measured I 1.13%, II 3.80%, total 3.02%
    {"samp51", 17845, 0.053},  // measured I 0.16%, II 15.30%, total 3.46%
    {"samp52", 22474, 0.064},  // measured I 3.46%, II 11.69%, total 4.32%
    {"samp53", 34378, 0.082},  // measured I 5.64%, II 9.00%, total 5.77%
    {"samp54", 8608, 0.062},   // measured I 0.75%, II 7.05%, total 4.14%
    {"samp61", 35060, 0.029},  // measured I 1.36%, II 6.55%, total 1.54%
    {"samp71", 15645, 0.037},  // measured I 0.57%, II 14.46%, total 2.14%
};
// Measured mean: type I 2.52%, type II 7.96%, total 3.87% (PCL 1.13's
// ProgressiveMorphologicalFilter, cell 1 m, max window 20, slope 0.3,
// initial distance 0.5 m, max distance 3 m: total 7.90%).
constexpr double kMaxMeanTotal = 0.045;

TEST(GroundData, IsprsFilterTestSamples) {
  if (!std::filesystem::exists(kDir + "/samp11.pcd")) {
    GTEST_SKIP() << "shared dataset absent: " << kDir;
  }
  double sum_total = 0, sum_type1 = 0, sum_type2 = 0;
  std::printf("sample   points  type I   type II  total    ms\n");
  for (const Sample& s : kSamples) {
    SCOPED_TRACE(s.name);
    const std::string path = kDir + "/" + s.name + ".pcd";
    auto cloud = ReadCloud(path);
    ASSERT_TRUE(cloud.ok()) << cloud.status().ToString();
    ASSERT_EQ(cloud->size(), s.points);
    ASSERT_TRUE(cloud->HasLabels());
    const auto start = std::chrono::steady_clock::now();
    auto ground = ExtractGround(*cloud, GroundOptions());
    const double ms = std::chrono::duration<double, std::milli>(
                          std::chrono::steady_clock::now() - start)
                          .count();
    ASSERT_TRUE(ground.ok()) << ground.status().ToString();
    auto errors = EvaluateGround(*ground, cloud->labels);
    ASSERT_TRUE(errors.ok()) << errors.status().ToString();
    std::printf("%s  %6zu  %6.2f%%  %6.2f%%  %6.2f%%  %5.0f\n", s.name,
                cloud->size(), 100 * errors->type1, 100 * errors->type2,
                100 * errors->total, ms);
    EXPECT_LE(errors->total, s.max_total);
    sum_total += errors->total;
    sum_type1 += errors->type1;
    sum_type2 += errors->type2;
  }
  const double n = sizeof(kSamples) / sizeof(kSamples[0]);
  std::printf("mean             %6.2f%%  %6.2f%%  %6.2f%%\n",
              100 * sum_type1 / n, 100 * sum_type2 / n, 100 * sum_total / n);
  EXPECT_LE(sum_total / n, kMaxMeanTotal);
}

}  // namespace
}  // namespace percept::cloud
