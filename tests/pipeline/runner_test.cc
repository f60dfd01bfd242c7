#include "percept/pipeline/runner.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "percept/core/atomic_file.h"
#include "pipeline/test_stages.h"

namespace percept::pipeline {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class RunnerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    registry_ = testing::TestRegistry();
    ws_ = (fs::path(::testing::TempDir()) /
           ("runner_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name())))
              .string();
    fs::remove_all(ws_);
    ResetCancel();
  }
  PipelineConfig Config(const std::string& stages, std::vector<std::string> sets = {}) {
    ConfigOverrides o;
    o.workspace = ws_;
    o.sets = std::move(sets);
    LoadResult r = LoadConfigFromString("version: 1\nstages:\n" + stages, "t.yaml", registry_, o);
    EXPECT_TRUE(r.ok()) << (r.errors.empty() ? "" : r.errors[0].ToString());
    return *r.config;
  }
  std::vector<std::string> Statuses(const RunReport& r) {
    std::vector<std::string> out;
    for (const auto& s : r.stages) out.push_back(s.status);
    return out;
  }
  json Manifest() { return json::parse(*ReadFile(ws_ + "/manifest.json")); }
  StageRegistry registry_;
  std::string ws_;
};

using V = std::vector<std::string>;

TEST_F(RunnerTest, RunsThenCachesThenInvalidates) {
  const std::string stages = "  - emit: {text: ab, count: 2}\n  - upper\n";
  RunReport r1 = RunPipeline(Config(stages), registry_, {});
  ASSERT_TRUE(r1.status.ok()) << r1.status.message();
  EXPECT_EQ(Statuses(r1), (V{"ran", "ran"}));
  EXPECT_EQ(*ReadFile(ws_ + "/upper/text.txt"), "ABAB");
  EXPECT_EQ(*ReadFile(ws_ + "/final.txt"), "ABAB");  // published
  EXPECT_EQ(r1.stages[0].metrics["chars"], 4);

  RunReport r2 = RunPipeline(Config(stages), registry_, {});
  EXPECT_EQ(Statuses(r2), (V{"cached", "cached"}));
  EXPECT_EQ(r2.stages[0].metrics["chars"], 4);  // metrics survive caching

  // A parameter change reruns that stage and, as its output changed, the next.
  RunReport r3 = RunPipeline(Config(stages, {"emit.count=3"}), registry_, {});
  EXPECT_EQ(Statuses(r3), (V{"ran", "ran"}));
  EXPECT_EQ(*ReadFile(ws_ + "/final.txt"), "ABABAB");

  // A tampered output is detected by its hash and rebuilt.
  std::ofstream(ws_ + "/upper/text.txt") << "tampered";
  RunReport r4 = RunPipeline(Config(stages, {"emit.count=3"}), registry_, {});
  EXPECT_EQ(Statuses(r4), (V{"cached", "ran"}));
  EXPECT_EQ(*ReadFile(ws_ + "/upper/text.txt"), "ABABAB");

  // A deleted published output is restored from the stage's folder.
  fs::remove(ws_ + "/final.txt");
  RunReport r5 = RunPipeline(Config(stages, {"emit.count=3"}), registry_, {});
  EXPECT_EQ(Statuses(r5), (V{"cached", "cached"}));
  EXPECT_EQ(*ReadFile(ws_ + "/final.txt"), "ABABAB");
}

TEST_F(RunnerTest, InputNamedByAParameter) {
  const std::string stages =
      "  - emit: {id: a, text: first}\n  - emit: {id: b, text: second}\n  - join: {second: a}\n";
  RunReport r = RunPipeline(Config(stages), registry_, {});
  ASSERT_TRUE(r.status.ok()) << r.status.message();
  // The unnamed input is the latest text (b); `second` names a.
  EXPECT_EQ(*ReadFile(ws_ + "/join/text.txt"), "secondfirst");
  // Changing the named entry's output invalidates the join.
  RunReport r2 = RunPipeline(
      Config("  - emit: {id: a, text: 1st}\n  - emit: {id: b, text: second}\n  - join: {second: a}\n"),
      registry_, {});
  EXPECT_EQ(Statuses(r2), (V{"ran", "cached", "ran"}));
  EXPECT_EQ(*ReadFile(ws_ + "/join/text.txt"), "second1st");
}

TEST_F(RunnerTest, ForceFromAndOnly) {
  const std::string stages = "  - emit: {id: a}\n  - emit: {id: b, text: x}\n  - upper: {input: a}\n";
  ASSERT_TRUE(RunPipeline(Config(stages), registry_, {}).status.ok());
  EXPECT_EQ(*ReadFile(ws_ + "/upper/text.txt"), "HELLO");  // input: a, not the latest (b)

  RunOptions force;
  force.force = true;
  EXPECT_EQ(Statuses(RunPipeline(Config(stages), registry_, force)), (V{"ran", "ran", "ran"}));

  RunOptions from;
  from.from = "b";
  EXPECT_EQ(Statuses(RunPipeline(Config(stages), registry_, from)), (V{"cached", "ran", "ran"}));

  RunOptions only;
  only.only = "upper";
  EXPECT_EQ(Statuses(RunPipeline(Config(stages), registry_, only)), (V{"skipped", "skipped", "ran"}));

  RunOptions bad;
  bad.only = "uper";
  RunReport r = RunPipeline(Config(stages), registry_, bad);
  EXPECT_EQ(r.status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status.message().find("did you mean 'upper'?"), std::string::npos);
}

TEST_F(RunnerTest, OnlyNeedsInputsFromAnEarlierRun) {
  RunOptions only;
  only.only = "upper";
  RunReport r = RunPipeline(Config("  - emit\n  - upper\n"), registry_, only);
  EXPECT_EQ(r.status.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status.message().find("'text' output of 'emit', which has not run"), std::string::npos);
  EXPECT_NE(r.status.message().find("run without --only first"), std::string::npos);
}

TEST_F(RunnerTest, FailedStageLeavesNothingPartial) {
  ASSERT_TRUE(RunPipeline(Config("  - emit\n"), registry_, {}).status.ok());
  const json before = Manifest();
  RunReport r = RunPipeline(Config("  - emit\n  - fail\n"), registry_, {});
  EXPECT_EQ(r.status.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(Statuses(r), (V{"cached", "failed"}));
  EXPECT_FALSE(fs::exists(ws_ + "/fail"));
  EXPECT_TRUE(fs::is_empty(ws_ + "/.tmp"));
  EXPECT_EQ(Manifest(), before);
  const json report = json::parse(*ReadFile(ws_ + "/report.json"));
  EXPECT_EQ(report["status"], "failed");
  EXPECT_EQ(report["stages"][1]["error"], "this stage always fails");
}

TEST_F(RunnerTest, CancelRegistersNothingAndResumes) {
  RunReport r = RunPipeline(Config("  - emit\n  - cancel\n  - upper\n"), registry_, {});
  EXPECT_EQ(r.status.code(), StatusCode::kCancelled);
  EXPECT_EQ(Statuses(r), (V{"ran", "cancelled"}));
  EXPECT_FALSE(fs::exists(ws_ + "/cancel"));
  EXPECT_FALSE(fs::exists(ws_ + "/upper"));
  EXPECT_TRUE(fs::is_empty(ws_ + "/.tmp"));
  EXPECT_TRUE(Manifest()["entries"].contains("emit"));
  EXPECT_FALSE(Manifest()["entries"].contains("cancel"));
  EXPECT_EQ(json::parse(*ReadFile(ws_ + "/report.json"))["status"], "cancelled");
  ResetCancel();
  RunReport again = RunPipeline(Config("  - emit\n  - upper\n"), registry_, {});
  EXPECT_EQ(Statuses(again), (V{"cached", "ran"}));
}

TEST_F(RunnerTest, ReportHasTimesMemoryAndMetrics) {
  ASSERT_TRUE(RunPipeline(Config("  - emit\n"), registry_, {}).status.ok());
  const json report = json::parse(*ReadFile(ws_ + "/report.json"));
  EXPECT_EQ(report["status"], "ok");
  const json& s = report["stages"][0];
  EXPECT_EQ(s["id"], "emit");
  EXPECT_EQ(s["status"], "ran");
  EXPECT_GE(s["wall_s"].get<double>(), 0.0);
  EXPECT_GE(s["cpu_s"].get<double>(), 0.0);
  EXPECT_GT(s["peak_rss_mb"].get<double>(), 0.0);
  EXPECT_EQ(s["metrics"]["chars"], 5);
  EXPECT_EQ(s["outputs"][0]["kind"], "text");
  const json m = Manifest();
  const json& a = m["entries"]["emit"]["artifacts"][0];
  EXPECT_EQ(a["path"], "emit/text.txt");
  EXPECT_EQ(a["hash"].get<std::string>().size(), 64u);
  EXPECT_EQ(a["producer"], "emit");
  EXPECT_EQ(m["entries"]["emit"]["cache_key"].get<std::string>().size(), 64u);
}

TEST_F(RunnerTest, UnwritableWorkspaceIsAClearError) {
  const std::string file = ws_ + "-file";
  ASSERT_TRUE(WriteFileAtomic(file, "x").ok());
  ConfigOverrides o;
  o.workspace = file + "/ws";
  LoadResult lr = LoadConfigFromString("version: 1\nstages:\n  - emit\n", "t.yaml", registry_, o);
  ASSERT_TRUE(lr.ok());
  RunReport r = RunPipeline(*lr.config, registry_, {});
  EXPECT_EQ(r.status.code(), StatusCode::kIoError);
  EXPECT_NE(r.status.message().find("cannot create the workspace " + file + "/ws"), std::string::npos)
      << r.status.message();
}

TEST_F(RunnerTest, CorruptManifestMeansRerunNotFailure) {
  ASSERT_TRUE(RunPipeline(Config("  - emit\n"), registry_, {}).status.ok());
  std::ofstream(ws_ + "/manifest.json") << "{ not json";
  RunReport r = RunPipeline(Config("  - emit\n"), registry_, {});
  ASSERT_TRUE(r.status.ok());
  EXPECT_EQ(Statuses(r), (V{"ran"}));
  EXPECT_TRUE(Manifest()["entries"].contains("emit"));
}

}  // namespace
}  // namespace percept::pipeline
