// The COLMAP-model pipeline (configs/colmap-model.yaml) on a model written by
// COLMAP 3.8 for Herz-Jesu-P8: import, export and evaluation against the
// Strecha ground truth. Skips when ../shared/datasets is absent.
#include <filesystem>
#include <algorithm>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "integration/run_util.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::Process;
using testing::RunPercept;

const std::string kModel = std::string(PERCEPT_SHARED_DATASETS) + "/sfm/colmap-models/herz-jesus-p8";
const std::string kGt = std::string(PERCEPT_SHARED_DATASETS) + "/sfm/herz-jesus-p8/gt_dense_cameras";

// Header comment lines, then the data records (groups of lines) sorted.
std::vector<std::string> Records(const std::string& text, int lines_per_record) {
  std::vector<std::string> header, records;
  std::istringstream in(text);
  std::string line, record;
  int n = 0;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#') {
      header.push_back(line);
      continue;
    }
    record += line + "\n";
    if (++n == lines_per_record) {
      records.push_back(record);
      record.clear();
      n = 0;
    }
  }
  std::sort(records.begin(), records.end());
  header.insert(header.end(), records.begin(), records.end());
  return header;
}

TEST(ColmapModelPipeline, ImportExportEvaluate) {
  if (!fs::exists(kModel + "/bin/images.bin") || !fs::exists(kGt)) {
    GTEST_SKIP() << "shared dataset absent: " << kModel << " or " << kGt;
  }
  const std::string ws = ::testing::TempDir() + "/colmap_model_ws";
  fs::remove_all(ws);
  auto r = RunPercept({"run", std::string(PERCEPT_SOURCE_DIR) + "/configs/colmap-model.yaml",
                       "--workspace", ws});
  ASSERT_EQ(r.exit_code, 0) << r.err;

  // The well-known outputs exist. Binary: byte for byte what COLMAP wrote
  // (we keep the stored order). Text: the same header and the same records
  // as COLMAP's own conversion; COLMAP's text writer iterates a hash map, so
  // its record order is not the binary order (see the dataset README).
  for (const auto& [f, lines_per_record] :
       std::vector<std::pair<std::string, int>>{{"cameras.txt", 1}, {"images.txt", 2}, {"points3D.txt", 1}}) {
    EXPECT_EQ(Records(Process::Slurp(ws + "/sparse/0/" + f), lines_per_record),
              Records(Process::Slurp(kModel + "/txt/" + f), lines_per_record))
        << f;
  }
  for (const char* f : {"cameras.bin", "images.bin", "points3D.bin"}) {
    EXPECT_EQ(Process::Slurp(ws + "/sparse/0/" + f), Process::Slurp(kModel + "/bin/" + f)) << f;
  }
  const std::string ply = Process::Slurp(ws + "/points.ply");
  EXPECT_EQ(ply.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u);
  EXPECT_NE(ply.find("element vertex 7554\n"), std::string::npos);  // 7546 points + 8 cameras

  std::ifstream in(ws + "/report.json");
  const json report = json::parse(in);
  ASSERT_EQ(report["stages"].size(), 3u);
  const json& ev = report["stages"][2]["metrics"];
  EXPECT_EQ(ev["matched_images"], 8);
  EXPECT_EQ(ev["inlier_images"], 8);
  // The dataset README measured 2.9 mm median centre error and 0.10 deg median
  // rotation error for this model; allow a margin above those.
  EXPECT_LT(ev["center_error"]["median"].get<double>(), 0.005);
  EXPECT_LT(ev["center_error"]["max"].get<double>(), 0.02);
  EXPECT_LT(ev["rotation_error_deg"]["median"].get<double>(), 0.2);
  EXPECT_GT(ev["center_error"]["median"].get<double>(), 0.0);
}

// evaluate with a COLMAP model as ground truth: the model against its own
// text copy must align exactly (zero error up to rounding).
TEST(ColmapModelPipeline, EvaluateAgainstAColmapModel) {
  if (!fs::exists(kModel + "/txt/images.txt")) GTEST_SKIP() << "shared dataset absent: " << kModel;
  const std::string dir = (fs::path(::testing::TempDir()) / "colmap_eval").lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir + "/eval.yaml") << "version: 1\nworkspace: ws\nstages:\n"
                                    << "  - import_model: {path: " << kModel << "/bin}\n"
                                    << "  - evaluate: {ground_truth: " << kModel << "/txt}\n";
  auto r = RunPercept({"run", dir + "/eval.yaml"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(dir + "/ws/report.json");
  const json ev = json::parse(in)["stages"][1]["metrics"];
  EXPECT_EQ(ev["format"], "colmap");
  EXPECT_EQ(ev["matched_images"], 8);
  EXPECT_LT(ev["center_error"]["max"].get<double>(), 1e-9);
  EXPECT_LT(ev["rotation_error_deg"]["max"].get<double>(), 1e-6);
  EXPECT_NEAR(ev["scale"].get<double>(), 1.0, 1e-9);
}

// A corrupt model is a runtime failure naming the file and byte offset, and
// leaves nothing registered.
TEST(ColmapModelPipeline, CorruptModelIsAClearRuntimeFailure) {
  if (!fs::exists(kModel + "/bin/images.bin")) GTEST_SKIP() << "shared dataset absent: " << kModel;
  const std::string dir = (fs::path(::testing::TempDir()) / "colmap_corrupt").lexically_normal().string();
  fs::remove_all(dir);
  fs::create_directories(dir + "/model");
  for (const char* f : {"cameras.bin", "images.bin", "points3D.bin"}) {
    fs::copy_file(kModel + "/bin/" + f, dir + "/model/" + f);
  }
  fs::resize_file(dir + "/model/images.bin", 1000);
  std::ofstream(dir + "/c.yaml") << "version: 1\nworkspace: ws\nstages:\n  - import_model: {path: model}\n";
  auto r = RunPercept({"run", dir + "/c.yaml"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(dir + "/model/images.bin"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("file has 1000 bytes"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/ws/import_model"));
}

}  // namespace
}  // namespace percept
