// Tests for percept/core/progress.h: the formatted line, thread-safe counting
// and a Finish that prints once.
#include "percept/core/progress.h"

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>

#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace percept {
namespace {

size_t CountOccurrences(const std::string& haystack,
                        const std::string& needle) {
  size_t n = 0;
  for (size_t pos = haystack.find(needle); pos != std::string::npos;
       pos = haystack.find(needle, pos + needle.size())) {
    ++n;
  }
  return n;
}

// Captures what Progress prints, whichever way it goes: stderr on a TTY, the
// default spdlog logger otherwise.
class ProgressOutput {
 public:
  ProgressOutput() : previous_(spdlog::default_logger()) {
    auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(log_);
    auto logger = std::make_shared<spdlog::logger>("progress_test", sink);
    logger->set_pattern("%v");
    logger->set_level(spdlog::level::info);
    spdlog::set_default_logger(logger);
    ::testing::internal::CaptureStderr();
  }
  ~ProgressOutput() {
    if (!stopped_) Stop();
  }
  std::string Stop() {
    stopped_ = true;
    const std::string err = ::testing::internal::GetCapturedStderr();
    spdlog::default_logger()->flush();
    spdlog::set_default_logger(previous_);
    return err + log_.str();
  }

 private:
  std::shared_ptr<spdlog::logger> previous_;
  std::ostringstream log_;
  bool stopped_ = false;
};

TEST(ProgressFormatTest, CountTotalPercentRateEta) {
  // 12 of 100 in 4 s: 3 per second, 88 left -> 29.33 s.
  EXPECT_EQ(Progress::FormatLine("features", 12, 100, "images", 4.0),
            "features: 12/100 images (12%), 3/s, ETA 0:29");
}

TEST(ProgressFormatTest, FractionalRate) {
  // 17 in 5 s: 3.4/s; 83 left -> 24.4 s.
  EXPECT_EQ(Progress::FormatLine("match", 17, 100, "pairs", 5.0),
            "match: 17/100 pairs (17%), 3.4/s, ETA 0:24");
}

TEST(ProgressFormatTest, RateWithThreeSignificantDigits) {
  // 1000 in 3 s: 333.33/s; 2000 left -> 6 s. 1000/3000 is 33.3%.
  EXPECT_EQ(Progress::FormatLine("x", 1000, 3000, "items", 3.0),
            "x: 1000/3000 items (33%), 333/s, ETA 0:06");
}

TEST(ProgressFormatTest, EtaInMinutesAndHours) {
  // 1 of 10000 in 1 s: 9999 s left = 2 h 46 min 39 s.
  EXPECT_EQ(Progress::FormatLine("slow", 1, 10000, "items", 1.0),
            "slow: 1/10000 items (0%), 1/s, ETA 2:46:39");
  // 10 of 1000 in 5 s: 2/s, 990 left -> 495 s = 8:15.
  EXPECT_EQ(Progress::FormatLine("mid", 10, 1000, "items", 5.0),
            "mid: 10/1000 items (1%), 2/s, ETA 8:15");
}

TEST(ProgressFormatTest, UnknownTotalShowsElapsed) {
  // total 0: no "/total", no percent, no ETA; the elapsed time instead.
  EXPECT_EQ(Progress::FormatLine("scan", 12, 0, "files", 4.0),
            "scan: 12 files, 3/s, 0:04 elapsed");
  EXPECT_EQ(Progress::FormatLine("scan", 150, 0, "files", 75.0),
            "scan: 150 files, 2/s, 1:15 elapsed");
}

TEST(ProgressFormatTest, CompleteShowsElapsed) {
  EXPECT_EQ(Progress::FormatLine("done", 100, 100, "images", 4.0),
            "done: 100/100 images (100%), 25/s, 0:04 elapsed");
}

TEST(ProgressFormatTest, NothingDoneYet) {
  // No rate yet, so no ETA can be given.
  EXPECT_EQ(Progress::FormatLine("start", 0, 50, "images", 0.0),
            "start: 0/50 images (0%), 0/s, 0:00 elapsed");
  EXPECT_EQ(Progress::FormatLine("start", 0, 50, "images", 2.0),
            "start: 0/50 images (0%), 0/s, 0:02 elapsed");
}

TEST(ProgressTest, AddFromSeveralThreadsSumsExactly) {
  Progress::SetPlainInterval(1e9);
  ProgressOutput output;
  {
    Progress progress("threads", 0, "items");
    constexpr int kThreads = 8;
    constexpr int kPerThread = 20000;
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&progress, t] {
        for (int i = 0; i < kPerThread; ++i)
          progress.Add(static_cast<uint64_t>(t % 3 + 1));
      });
    }
    for (std::thread& th : threads) th.join();
    // Sum over t of (t % 3 + 1): t = 0..7 -> 1+2+3+1+2+3+1+2 = 15.
    EXPECT_EQ(progress.done(), 15u * kPerThread);
    progress.Finish();
  }
  output.Stop();
  Progress::SetPlainInterval(5.0);
}

TEST(ProgressTest, AddDefaultsToOne) {
  Progress::SetPlainInterval(1e9);
  ProgressOutput output;
  Progress progress("one", 10, "items");
  progress.Add();
  progress.Add();
  progress.Add(5);
  EXPECT_EQ(progress.done(), 7u);
  progress.Finish();
  output.Stop();
  Progress::SetPlainInterval(5.0);
}

TEST(ProgressTest, FinishPrintsOnce) {
  Progress::SetPlainInterval(1e9);
  ProgressOutput output;
  {
    Progress progress("unique_finish_label", 3, "images");
    progress.Add(3);
    progress.Finish();
    progress.Finish();
    progress.Finish();
  }  // the destructor does not print again
  const std::string printed = output.Stop();
  Progress::SetPlainInterval(5.0);
  EXPECT_EQ(CountOccurrences(printed, "unique_finish_label:"), 1u) << printed;
  EXPECT_NE(printed.find("unique_finish_label: 3/3 images (100%)"),
            std::string::npos)
      << printed;
}

TEST(ProgressTest, DestructorFinishes) {
  Progress::SetPlainInterval(1e9);
  ProgressOutput output;
  { Progress progress("destructor_label", 0, "pairs"); }
  const std::string printed = output.Stop();
  Progress::SetPlainInterval(5.0);
  EXPECT_EQ(CountOccurrences(printed, "destructor_label: 0 pairs"), 1u)
      << printed;
}

TEST(ProgressTest, PlainIntervalZeroPrintsOnEveryAdd) {
  // While stderr is captured it is a file, not a TTY, so the plain (logged)
  // output is used and the interval applies.
  ProgressOutput output;
  Progress::SetPlainInterval(0.0);
  {
    Progress progress("every_add_label", 4, "items");
    for (int i = 0; i < 4; ++i) progress.Add();
    progress.Finish();
  }
  Progress::SetPlainInterval(5.0);
  const std::string printed = output.Stop();
  // Four updates and the final line.
  EXPECT_EQ(CountOccurrences(printed, "every_add_label:"), 5u) << printed;
  EXPECT_NE(printed.find("every_add_label: 1/4 items (25%)"), std::string::npos)
      << printed;
  EXPECT_NE(printed.find("every_add_label: 4/4 items (100%)"),
            std::string::npos)
      << printed;
}

}  // namespace
}  // namespace percept
