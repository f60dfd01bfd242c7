// Progress over long work. On a TTY: one line redrawn in place with count,
// rate and ETA (at most 10 times a second). Otherwise (logs, CI): a plain line
// every few seconds and one at the end.
#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace percept {

class Progress {
 public:
  // total == 0 means unknown. `unit` names the items ("images", "pairs").
  Progress(std::string label, uint64_t total, std::string unit = "items");
  ~Progress();

  void Add(uint64_t n = 1);  // thread safe
  void Finish();             // prints the final line once
  uint64_t done() const { return done_; }

  // Formatting, exposed for tests: "12/100 images (12%), 3.4/s, ETA 0:26".
  static std::string FormatLine(const std::string& label, uint64_t done, uint64_t total,
                                const std::string& unit, double elapsed_s);

  // Where output goes: a TTY or not (detected from stderr), and how often the
  // plain line is printed. For tests.
  static void SetPlainInterval(double seconds);

 private:
  void Print(bool final);

  std::string label_, unit_;
  uint64_t total_;
  uint64_t done_ = 0;
  bool tty_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_, last_print_;
  std::mutex mutex_;
};

}  // namespace percept
