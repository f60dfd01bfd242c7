#include "percept/pipeline/config.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "pipeline/test_stages.h"
#include "percept/stages/core.h"

namespace percept::pipeline {
namespace {

namespace fs = std::filesystem;

class ConfigTest : public ::testing::Test {
 protected:
  void SetUp() override { registry_ = testing::TestRegistry(); }
  LoadResult Load(const std::string& text, const ConfigOverrides& o = {}) {
    return LoadConfigFromString(text, "configs/x.yaml", registry_, o);
  }
  static std::vector<std::string> Messages(const LoadResult& r) {
    std::vector<std::string> out;
    for (const auto& e : r.errors) out.push_back(e.ToString());
    return out;
  }
  StageRegistry registry_;
};

TEST_F(ConfigTest, ValidConfigFillsDefaults) {
  LoadResult r = Load("version: 1\nworkspace: ws\nstages:\n  - emit: {text: abc}\n  - upper\n");
  ASSERT_TRUE(r.ok()) << ::testing::PrintToString(Messages(r));
  const PipelineConfig& c = *r.config;
  ASSERT_EQ(c.stages.size(), 2u);
  EXPECT_EQ(c.stages[0].id, "emit");
  EXPECT_EQ(c.stages[0].params["text"], "abc");
  EXPECT_EQ(c.stages[0].params["count"], 1);
  EXPECT_DOUBLE_EQ(c.stages[0].params["ratio"].get<double>(), 0.8);
  EXPECT_EQ(c.stages[1].type, "upper");
  // Relative workspace resolves against the config's folder.
  EXPECT_EQ(c.workspace, (fs::current_path() / "configs" / "ws").lexically_normal().string());
}

TEST_F(ConfigTest, MisspeltKeyHasPositionAndSuggestion) {
  LoadResult r = Load("version: 1\nstages:\n  - emit:\n      cuont: 3\n");
  ASSERT_FALSE(r.ok());
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_EQ(r.errors[0].ToString(),
            "configs/x.yaml:4:7: unknown key 'cuont' in stage 'emit'; did you mean 'count'?");
}

TEST_F(ConfigTest, ReportsEveryErrorInFileOrder) {
  LoadResult r = Load(
      "version: 1\n"
      "stages:\n"
      "  - emit: {count: many, ratio: 1.5}\n"
      "  - uper\n"
      "  - emit: {texts: a}\n");
  const auto m = Messages(r);
  ASSERT_EQ(m.size(), 5u) << ::testing::PrintToString(m);
  EXPECT_EQ(m[0], "configs/x.yaml:3:19: key 'count' in stage 'emit': expected an integer in [1, 10], got 'many'");
  EXPECT_EQ(m[1], "configs/x.yaml:3:32: key 'ratio' in stage 'emit': 1.5 is out of range; expected a number in [0, 1]");
  EXPECT_EQ(m[2], "configs/x.yaml:4:5: unknown stage 'uper'; did you mean 'upper'?");
  EXPECT_NE(m[3].find("configs/x.yaml:5:5: entry id 'emit' is used twice (first at line 3)"), std::string::npos);
  EXPECT_EQ(m[4], "configs/x.yaml:5:12: unknown key 'texts' in stage 'emit'; did you mean 'text'?");
}

TEST_F(ConfigTest, MissingInputIsAnError) {
  LoadResult r = Load("version: 1\nstages:\n  - upper\n");
  const auto m = Messages(r);
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0], "configs/x.yaml:3:5: stage 'upper' needs a 'text' input, but no earlier stage "
                  "produces one; stages that do: cancel, emit, fail, join, upper");
}

TEST_F(ConfigTest, IdsAndInputs) {
  LoadResult ok = Load(
      "version: 1\nstages:\n  - emit: {id: a}\n  - emit: {id: b, text: x}\n  - upper: {input: a}\n");
  ASSERT_TRUE(ok.ok()) << ::testing::PrintToString(Messages(ok));
  EXPECT_EQ(ok.config->stages[2].input_ids, std::vector<std::string>{"a"});
  LoadResult bad = Load("version: 1\nstages:\n  - emit: {id: a}\n  - upper: {input: aa}\n");
  const auto m = Messages(bad);
  ASSERT_GE(m.size(), 1u);
  EXPECT_EQ(m[0], "configs/x.yaml:4:20: key 'input' in stage 'upper': 'aa' is not the id of an "
                  "earlier entry; did you mean 'a'?");
  LoadResult bad_id = Load("version: 1\nstages:\n  - emit: {id: 'a b'}\n");
  ASSERT_EQ(bad_id.errors.size(), 1u);
  EXPECT_NE(bad_id.errors[0].message.find("letters, digits"), std::string::npos);
}

TEST_F(ConfigTest, InputNamedByAParameter) {
  LoadResult ok = Load(
      "version: 1\nstages:\n  - emit: {id: a}\n  - emit: {id: b, text: x}\n  - join: {second: a}\n");
  ASSERT_TRUE(ok.ok()) << ::testing::PrintToString(Messages(ok));
  const auto typo = Messages(Load("version: 1\nstages:\n  - emit: {id: ab}\n  - join: {second: abc}\n"));
  ASSERT_EQ(typo.size(), 1u) << ::testing::PrintToString(typo);
  EXPECT_EQ(typo[0], "configs/x.yaml:4:20: key 'second' in stage 'join': 'abc' is not the id of an "
                     "earlier entry; did you mean 'ab'?");
  // A later entry is not an input.
  const auto later = Messages(Load("version: 1\nstages:\n  - emit: {id: a}\n  - join: {second: b}\n"
                                   "  - emit: {id: b}\n"));
  ASSERT_EQ(later.size(), 1u) << ::testing::PrintToString(later);
  EXPECT_NE(later[0].find("'b' is not the id of an earlier entry"), std::string::npos);
}

TEST_F(ConfigTest, TopLevelChecks) {
  const auto m = Messages(Load("versoin: 1\nthreads: -1\nstages: []\n"));
  ASSERT_EQ(m.size(), 4u) << ::testing::PrintToString(m);
  EXPECT_EQ(m[0], "configs/x.yaml:1:1: unknown top-level key 'versoin'; did you mean 'version'?");
  EXPECT_EQ(m[1], "configs/x.yaml:1:1: missing 'version: 1' at the top level");
  EXPECT_EQ(m[2], "configs/x.yaml:2:10: key 'threads' in the top level: -1 is out of range; expected an integer in [0, 1024]");
  EXPECT_NE(m[3].find("configs/x.yaml:3:9: 'stages' must be a non-empty list"), std::string::npos);
}

TEST_F(ConfigTest, InvalidYamlHasPosition) {
  LoadResult r = Load("version: 1\nstages:\n  - emit: {text: [unclosed\n");
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_EQ(r.errors[0].pos.file, "configs/x.yaml");
  EXPECT_GT(r.errors[0].pos.line, 0);
  EXPECT_NE(r.errors[0].message.find("invalid YAML"), std::string::npos);
}

TEST_F(ConfigTest, EmptyAndNonMapConfigs) {
  for (const char* text : {"", "# only a comment\n", "- a\n- b\n", "just a string"}) {
    LoadResult r = Load(text);
    ASSERT_EQ(r.errors.size(), 1u) << text;
    EXPECT_EQ(r.errors[0].ToString(),
              "configs/x.yaml:1:1: expected a map with keys version, workspace, threads, seed and stages")
        << text;
  }
  LoadResult no_stages = Load("version: 1\n");
  ASSERT_EQ(no_stages.errors.size(), 1u);
  EXPECT_EQ(no_stages.errors[0].message, "missing the key 'stages' (a list of stages)");
  LoadResult bad_entry = Load("version: 1\nstages:\n  - {emit: {}, upper: {}}\n  - emit: [1, 2]\n");
  ASSERT_EQ(bad_entry.errors.size(), 2u);
  EXPECT_EQ(bad_entry.errors[0].ToString(), "configs/x.yaml:3:5: each stage must be a one-key map 'TYPE: {parameters}'");
  EXPECT_EQ(bad_entry.errors[1].ToString(), "configs/x.yaml:4:11: the parameters of stage 'emit' must be a map");
}

TEST_F(ConfigTest, DuplicateKeyIsAnError) {
  LoadResult r = Load("version: 1\nstages:\n  - emit:\n      text: a\n      text: b\n");
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_EQ(r.errors[0].ToString(), "configs/x.yaml:5:7: duplicate key 'text' (first at line 4)");
}

TEST_F(ConfigTest, SetOverridesAreValidated) {
  ConfigOverrides o;
  o.sets = {"emit.count=3", "emit.text=[1]", "seed=7", "emti.count=2", "emit.cont=1", "emit.ratio=2"};
  LoadResult r = Load("version: 1\nstages:\n  - emit\n", o);
  const auto m = Messages(r);
  ASSERT_EQ(m.size(), 4u) << ::testing::PrintToString(m);
  EXPECT_EQ(m[0], "--set emti.count=2: no stage entry 'emti' in the config; did you mean 'emit'? (entries: emit)");
  EXPECT_EQ(m[1], "--set emit.cont=1: unknown key 'cont' in stage 'emit'; did you mean 'count'?");
  EXPECT_EQ(m[2], "--set emit.text=[1]: key 'text' in stage 'emit': expected a string, got a list");
  EXPECT_EQ(m[3], "--set emit.ratio=2: key 'ratio' in stage 'emit': 2 is out of range; expected a number in [0, 1]");

  ConfigOverrides good;
  good.sets = {"emit.count=3", "seed=7", "emit.dir=rel/here"};
  LoadResult ok = Load("version: 1\nstages:\n  - emit: {dir: inconfig}\n", good);
  ASSERT_TRUE(ok.ok()) << ::testing::PrintToString(Messages(ok));
  EXPECT_EQ(ok.config->stages[0].params["count"], 3);
  EXPECT_EQ(ok.config->seed, 7u);
  // Paths from the command line resolve against the current folder.
  EXPECT_EQ(ok.config->stages[0].params["dir"],
            (fs::current_path() / "rel/here").lexically_normal().string());
  LoadResult from_file = Load("version: 1\nstages:\n  - emit: {dir: inconfig}\n");
  EXPECT_EQ(from_file.config->stages[0].params["dir"],
            (fs::current_path() / "configs/inconfig").lexically_normal().string());
}

TEST_F(ConfigTest, CoreStagesValidateTheirParameters) {
  StageRegistry core;
  ASSERT_TRUE(stages::RegisterCoreStages(core).ok());
  const std::string images = std::string(PERCEPT_SOURCE_DIR) + "/datasets/herz-jesus-p8/images";
  LoadResult r = LoadConfigFromString(
      "version: 1\nstages:\n  - import_images:\n      path: " + images +
          "\n      camera: {model: PINHOL, params: [1, 2]}\n  - import_images: {id: b, path: "
          "/no/such/folder}\n  - import_images: {id: c, path: " +
          images + ", camera: {model: PINHOLE, params: [1, 2, 3]}}\n",
      "x.yaml", core);
  const auto m = Messages(r);
  ASSERT_EQ(m.size(), 3u) << ::testing::PrintToString(m);
  EXPECT_NE(m[0].find("x.yaml:5:23: key 'camera.model' in stage 'import_images': 'PINHOL' is not "
                      "accepted; expected one of: SIMPLE_PINHOLE, PINHOLE"),
            std::string::npos);
  EXPECT_NE(m[0].find("did you mean 'PINHOLE'?"), std::string::npos);
  EXPECT_EQ(m[1], "x.yaml:6:34: key 'path' in stage 'import_images' (id 'b'): '/no/such/folder' does not exist");
  EXPECT_NE(m[2].find("key 'camera.params' in stage 'import_images' (id 'c'): model PINHOLE takes "
                      "4 parameters (fx, fy, cx, cy), got 3"),
            std::string::npos);
}

}  // namespace
}  // namespace percept::pipeline
