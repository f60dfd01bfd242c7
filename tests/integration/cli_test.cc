// End-to-end tests of the percept command line: the README's default
// pipeline, exit codes, error messages, caching and interrupts.
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "integration/run_util.h"

namespace percept {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::Process;
using testing::Result;
using testing::RunPercept;

const std::string kSource = PERCEPT_SOURCE_DIR;
const std::string kImages = kSource + "/datasets/herz-jesus-p8/images";

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = (fs::path(::testing::TempDir()) /
            ("cli_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name())))
               .string();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  std::string Write(const std::string& name, const std::string& text) {
    const std::string path = dir_ + "/" + name;
    fs::create_directories(fs::path(path).parent_path());
    std::ofstream(path, std::ios::binary) << text;
    return path;
  }
  std::string ImportConfig(const std::string& images, const std::string& extra = "") {
    return Write("x.yaml", "version: 1\nworkspace: ws\nstages:\n  - import_images:\n      path: " +
                               images + "\n" + extra);
  }
  json Report() {
    std::ifstream in(dir_ + "/ws/report.json");
    return json::parse(in);
  }
  std::string dir_;
};

TEST_F(CliTest, Version) {
  Result r = RunPercept({"version"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out.rfind("percept ", 0), 0u) << r.out;
}

TEST_F(CliTest, UsageErrorsExitWithTwo) {
  EXPECT_EQ(RunPercept({}).exit_code, 2);
  EXPECT_EQ(RunPercept({"frobnicate"}).exit_code, 2);
  EXPECT_EQ(RunPercept({"run"}).exit_code, 2);
  EXPECT_EQ(RunPercept({"run", "x.yaml", "--no-such-flag"}).exit_code, 2);
  EXPECT_EQ(RunPercept({"--help"}).exit_code, 0);
  Result missing = RunPercept({"run", dir_ + "/absent.yaml"});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.err.find(dir_ + "/absent.yaml: no such config file"), std::string::npos);
}

TEST_F(CliTest, DefaultPipelineRunsAndReports) {
  const std::string ws = dir_ + "/ws";
  Result r = RunPercept({"run", kSource + "/configs/default.yaml", "--workspace", ws});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("outputs in " + ws), std::string::npos) << r.out;
  std::ifstream in(ws + "/report.json");
  const json report = json::parse(in);
  EXPECT_EQ(report["status"], "ok");
  EXPECT_EQ(report["stages"][0]["id"], "import_images");
  EXPECT_EQ(report["stages"][0]["metrics"]["images"], 8);
  EXPECT_EQ(report["stages"][0]["metrics"]["skipped"], 0);
  std::ifstream images_in(ws + "/import_images/images.json");
  const json images = json::parse(images_in);
  ASSERT_EQ(images["images"].size(), 8u);
  EXPECT_EQ(images["images"][0]["name"], "0000.jpg");
  EXPECT_EQ(images["images"][0]["width"], 1536);
  EXPECT_EQ(images["images"][0]["height"], 1024);
  EXPECT_EQ(images["cameras"][0]["model"], "PINHOLE");
  ASSERT_EQ(report["stages"].size(), 8u);  // through sfm, bundle_adjustment, export, evaluate
  const json& verification = report["stages"][3];
  EXPECT_EQ(verification["id"], "verification");
  EXPECT_EQ(verification["metrics"]["pairs_tried"], 28);  // 8 images, exhaustive
  // Every adjacent pair of this sequence overlaps strongly; far pairs may not.
  EXPECT_GE(verification["metrics"]["pairs_verified"].get<int>(), 7);

  Result again = RunPercept({"run", kSource + "/configs/default.yaml", "--workspace", ws});
  ASSERT_EQ(again.exit_code, 0);
  EXPECT_NE(again.out.find("0 ran, 8 cached"), std::string::npos) << again.out;
  // The summary ends with what the mapper did and the error against ground truth.
  EXPECT_NE(again.out.find("sfm: 8 of 8 images registered"), std::string::npos) << again.out;
  EXPECT_NE(again.out.find("evaluate: 8 of 8 ground-truth cameras matched"), std::string::npos)
      << again.out;
}

TEST_F(CliTest, MisspeltKeyIsAConfigError) {
  // The example of the foundation issue, verbatim.
  const std::string cfg = ImportConfig(kImages, "  - features:\n      max_featres: 8192\n");
  Result r = RunPercept({"validate", cfg});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(cfg + ":7:7: unknown key 'max_featres' in stage 'features'; did you mean "
                             "'max_features'?"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(RunPercept({"run", cfg}).exit_code, 2);
  EXPECT_FALSE(fs::exists(dir_ + "/ws")) << "nothing may run on a config error";
}

TEST_F(CliTest, WrongTypeIsAConfigError) {
  const std::string cfg = ImportConfig(kImages, "      max_images: lots\n");
  Result r = RunPercept({"run", cfg});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(cfg + ":6:19: key 'max_images' in stage 'import_images': expected an "
                             "integer >= 0, got 'lots'"),
            std::string::npos)
      << r.err;
}

TEST_F(CliTest, MissingInputFolderIsAConfigError) {
  const std::string cfg = ImportConfig("no/such/images");
  Result r = RunPercept({"run", cfg});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(cfg + ":5:13: key 'path' in stage 'import_images': '" + dir_ +
                       "/no/such/images' does not exist (given as 'no/such/images')"),
            std::string::npos)
      << r.err;
}

TEST_F(CliTest, SetOverridesFromTheCommandLine) {
  const std::string cfg = ImportConfig(kImages);
  Result r = RunPercept({"run", cfg, "--set", "import_images.max_images=3"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(Report()["stages"][0]["metrics"]["images"], 3);
  Result bad = RunPercept({"run", cfg, "--set", "import_images.max_image=3"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--set import_images.max_image=3: unknown key 'max_image' in stage "
                         "'import_images'; did you mean 'max_images'?"),
            std::string::npos)
      << bad.err;
}

TEST_F(CliTest, CorruptImagesAreSkippedWithAWarning) {
  const std::string images = dir_ + "/images";
  fs::create_directories(images);
  for (const char* name : {"0000.jpg", "0001.jpg", "0002.jpg"}) {
    fs::copy_file(kImages + "/" + name, images + "/" + name);
  }
  Write("images/garbage.jpg", "this is not a JPEG at all");
  std::string good = Process::Slurp(kImages + "/0003.jpg");
  Write("images/truncated.jpg", good.substr(0, good.size() / 2));
  Write("images/notes.txt", "ignored: not an image extension");
  Result r = RunPercept({"run", ImportConfig(images)});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find(images + "/garbage.jpg: byte 0: not a JPEG, PNG"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(images + "/truncated.jpg: byte " + std::to_string(good.size() / 2) +
                       ": JPEG has no end-of-image marker: the file is truncated"),
            std::string::npos)
      << r.err;
  const json report = Report();
  EXPECT_EQ(report["stages"][0]["metrics"]["images"], 3);
  EXPECT_EQ(report["stages"][0]["metrics"]["skipped"], 2);
}

// A folder of symbolic links (how benchmarks assemble image sets): each
// image is named by its link, with or without a trailing slash on the path.
TEST_F(CliTest, SymlinkedImagesKeepTheirLinkNames) {
  const std::string images = dir_ + "/links";
  fs::create_directories(images);
  fs::create_symlink(kImages + "/0000.jpg", images + "/a.jpg");
  fs::create_symlink(kImages + "/0001.jpg", images + "/b.jpg");
  for (const std::string& path : {images, images + "/"}) {
    Result r = RunPercept({"run", ImportConfig(path), "--force"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    std::ifstream in(dir_ + "/ws/import_images/images.json");
    const json list = json::parse(in);
    ASSERT_EQ(list["images"].size(), 2u);
    EXPECT_EQ(list["images"][0]["name"], "a.jpg");
    EXPECT_EQ(list["images"][1]["name"], "b.jpg");
  }
}

TEST_F(CliTest, EmptyOrUnreadableFolderIsARuntimeFailure) {
  fs::create_directories(dir_ + "/empty");
  Result empty = RunPercept({"run", ImportConfig(dir_ + "/empty")});
  EXPECT_EQ(empty.exit_code, 1);
  EXPECT_NE(empty.err.find(dir_ + "/empty: no image files"), std::string::npos) << empty.err;

  Write("bad/a.jpg", "junk");
  Write("bad/b.png", "junk");
  Result bad = RunPercept({"run", ImportConfig(dir_ + "/bad")});
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.err.find("none of the 2 image files could be read"), std::string::npos) << bad.err;
  EXPECT_EQ(Report()["status"], "failed");
  EXPECT_FALSE(fs::exists(dir_ + "/ws/import_images"));
}

TEST_F(CliTest, UnwritableWorkspaceIsARuntimeFailure) {
  // Tests may run as root, for whom permission bits do not stop writes: a
  // workspace below a regular file cannot be created by anyone.
  Write("blocker", "a file, not a folder");
  Result r = RunPercept({"run", ImportConfig(kImages), "--workspace", dir_ + "/blocker/ws"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("cannot create the workspace " + dir_ + "/blocker/ws"), std::string::npos)
      << r.err;
}

TEST_F(CliTest, InterruptLeavesNothingPartialAndTheRerunResumes) {
  const std::string cfg = ImportConfig(kImages);
  // Slow each image down so the interrupt lands mid-stage.
  Process p({"run", cfg}, {"PERCEPT_TEST_TICK_DELAY_MS=400"});
  for (int i = 0; i < 100 && p.StderrSoFar().find("[1/1] import_images") == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  p.Signal(SIGINT);
  Result r = p.Wait();
  EXPECT_EQ(r.exit_code, 130) << r.err;
  EXPECT_NE(r.err.find("interrupted"), std::string::npos) << r.err;
  const std::string ws = dir_ + "/ws";
  EXPECT_FALSE(fs::exists(ws + "/import_images"));
  EXPECT_TRUE(!fs::exists(ws + "/.tmp") || fs::is_empty(ws + "/.tmp"));
  if (fs::exists(ws + "/manifest.json")) {
    std::ifstream in(ws + "/manifest.json");
    EXPECT_FALSE(json::parse(in)["entries"].contains("import_images"));
  }
  EXPECT_EQ(Report()["status"], "cancelled");
  EXPECT_EQ(Report()["stages"][0]["status"], "cancelled");

  Result resume = RunPercept({"run", cfg});
  ASSERT_EQ(resume.exit_code, 0) << resume.err;
  EXPECT_NE(resume.out.find("1 ran, 0 cached"), std::string::npos) << resume.out;
  Result cached = RunPercept({"run", cfg});
  EXPECT_NE(cached.out.find("0 ran, 1 cached"), std::string::npos) << cached.out;
}

TEST_F(CliTest, StagesCommand) {
  Result list = RunPercept({"stages"});
  EXPECT_EQ(list.exit_code, 0);
  for (const char* s : {"import_images", "import_model", "export", "evaluate"}) {
    EXPECT_NE(list.out.find(s), std::string::npos) << s;
  }
  Result one = RunPercept({"stages", "import_images"});
  EXPECT_EQ(one.exit_code, 0);
  EXPECT_NE(one.out.find("max_images"), std::string::npos);
  Result unknown = RunPercept({"stages", "import_image"});
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_NE(unknown.err.find("did you mean 'import_images'?"), std::string::npos);
}

TEST_F(CliTest, StagesDocIsCurrent) {
  Result r = RunPercept({"stages", "--markdown"});
  ASSERT_EQ(r.exit_code, 0);
  EXPECT_EQ(Process::Slurp(kSource + "/docs/stages.md"), r.out)
      << "docs/stages.md has drifted; regenerate it with: "
         "build/apps/percept/percept stages --markdown > docs/stages.md";
}

}  // namespace
}  // namespace percept
