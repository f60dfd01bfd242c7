// EstimateExtractionMemory must bound the real peak: each extraction runs in a
// child process (this test binary started again with
// PERCEPT_FEATURES_MEMORY_CHILD set, which extracts before main() and exits)
// whose peak RSS, less the peak of a child that extracts nothing, must stay
// below the estimate.
#include <gtest/gtest.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "percept/features/features.h"

extern char** environ;

namespace percept::features {
namespace {

namespace fs = std::filesystem;

constexpr char kChildVariable[] = "PERCEPT_FEATURES_MEMORY_CHILD";

// The peak RSS of this process since exec, from /proc/self/status (VmHWM).
// (getrusage and wait4 report a maximum that includes the parent's memory
// that a vfork-style spawn shared before exec.)
size_t PeakRssBytes() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stoull(line.substr(6)) * 1024;
  }
  return 0;
}

// In the child: "OUT none" or "OUT TYPE MAX_FEATURES MAX_IMAGE_SIZE THREADS
// PATH"; writes its peak RSS in bytes to OUT.
int RunChildIfRequested() {
  const char* spec = std::getenv(kChildVariable);
  if (spec == nullptr) return 0;
  std::istringstream in(spec);
  std::string out, type;
  in >> out >> type;
  if (type != "none") {
    FeatureOptions o;
    int threads = 1;
    std::string path;
    in >> o.max_features >> o.max_image_size >> threads;
    std::getline(in >> std::ws, path);
    auto t = FeatureTypeFromName(type);
    if (!t.ok()) _exit(4);
    o.type = *t;
    cv::setNumThreads(threads);
    auto f = ExtractFeatures(path, o);
    if (!f.ok()) {
      std::fprintf(stderr, "%s\n", f.status().ToString().c_str());
      _exit(3);
    }
  }
  std::ofstream(out) << PeakRssBytes() << "\n";
  _exit(0);
}
[[maybe_unused]] const int kChild = RunChildIfRequested();

struct ChildRun {
  int exit_code = -1;
  size_t peak_bytes = 0;
};

ChildRun RunChild(const std::string& spec) {
  const std::string exe = fs::read_symlink("/proc/self/exe").string();
  const std::string out =
      (fs::temp_directory_path() /
       ("percept_memory_child_" + std::to_string(::getpid()) + ".txt"))
          .string();
  const std::string variable =
      std::string(kChildVariable) + "=" + out + " " + spec;
  std::vector<char*> env;
  for (char** e = environ; *e != nullptr; ++e) {
    if (std::strncmp(*e, kChildVariable, std::strlen(kChildVariable)) != 0)
      env.push_back(*e);
  }
  env.push_back(const_cast<char*>(variable.c_str()));
  env.push_back(nullptr);
  std::string filter = "--gtest_filter=-*";
  char* argv[] = {const_cast<char*>(exe.c_str()), filter.data(), nullptr};
  ChildRun run;
  pid_t pid = 0;
  if (posix_spawn(&pid, exe.c_str(), nullptr, nullptr, argv, env.data()) != 0)
    return run;
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) return run;
  run.exit_code =
      WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  std::ifstream in(out);
  in >> run.peak_bytes;
  std::error_code ec;
  fs::remove(out, ec);
  return run;
}

class TempDir {
 public:
  TempDir() {
    path_ = fs::temp_directory_path() /
            ("percept_memory_test_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string Sub(const std::string& name) const {
    return (path_ / name).string();
  }

 private:
  fs::path path_;
};

void ExpectBounded(const std::string& path, FeatureType type,
                   int max_image_size, int threads, uint32_t width,
                   uint32_t height, size_t baseline) {
  FeatureOptions o;
  o.type = type;
  o.max_image_size = max_image_size;
  const size_t estimate = EstimateExtractionMemory(width, height, o);
  const ChildRun run = RunChild(std::string(FeatureTypeName(type)) + " " +
                                std::to_string(o.max_features) + " " +
                                std::to_string(max_image_size) + " " +
                                std::to_string(threads) + " " + path);
  ASSERT_EQ(run.exit_code, 0) << path;
  const size_t used = run.peak_bytes > baseline ? run.peak_bytes - baseline : 0;
  std::printf(
      "[ %s %ux%u max_image_size %d, %d thread(s) ] peak RSS %zu MiB (%zu MiB "
      "above an "
      "idle child), estimate %zu MiB\n",
      FeatureTypeName(type), width, height, max_image_size, threads,
      run.peak_bytes >> 20, used >> 20, estimate >> 20);
  EXPECT_LE(used, estimate) << path;
  // A useful bound, not a huge one.
  EXPECT_LT(estimate, 3 * used + (size_t{64} << 20)) << path;
}

TEST(MemoryEstimate, BoundsThePeakOfSyntheticExtractions) {
  const ChildRun idle = RunChild("none");
  ASSERT_EQ(idle.exit_code, 0);
  ASSERT_GT(idle.peak_bytes, 0u);
  // Blurred noise: the most keypoints per pixel (SIFT finds ~ 1 per 25 px).
  TempDir dir;
  cv::Mat noise(1024, 1536, CV_8U);
  cv::RNG rng(1);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 1.5);
  cv::normalize(noise, noise, 0, 255, cv::NORM_MINMAX);
  const std::string path = dir.Sub("noise.png");
  ASSERT_TRUE(cv::imwrite(path, noise));
  for (FeatureType type : {FeatureType::kSift, FeatureType::kRootSift,
                           FeatureType::kOrb, FeatureType::kAkaze}) {
    SCOPED_TRACE(FeatureTypeName(type));
    ExpectBounded(path, type, 3200, 1, 1536, 1024, idle.peak_bytes);
  }
  ExpectBounded(path, FeatureType::kSift, 800, 2, 1536, 1024, idle.peak_bytes);
}

TEST(MemoryEstimate, BoundsThePeakOfRealExtractions) {
  const ChildRun idle = RunChild("none");
  ASSERT_EQ(idle.exit_code, 0);
  ExpectBounded(PERCEPT_SOURCE_DIR "/datasets/herz-jesus-p8/images/0000.jpg",
                FeatureType::kSift, 3200, 1, 1536, 1024, idle.peak_bytes);
  const std::string full =
      PERCEPT_SHARED_DATASETS "/sfm/herz-jesus-p8/images/0000.jpg";
  if (!fs::exists(full)) GTEST_SKIP() << "shared dataset absent: " << full;
  ExpectBounded(full, FeatureType::kSift, 3200, 2, 3072, 2048, idle.peak_bytes);
}

}  // namespace
}  // namespace percept::features
