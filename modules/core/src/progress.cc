#include "percept/core/progress.h"

#include <unistd.h>

#include <atomic>
#include <cstdio>

#include <spdlog/spdlog.h>

namespace percept {
namespace {

std::atomic<double> g_plain_interval_s{5.0};

std::string FormatDuration(double s) {
  if (s < 0) s = 0;
  const long total = static_cast<long>(s + 0.5);
  char buf[32];
  if (total >= 3600) {
    std::snprintf(buf, sizeof(buf), "%ld:%02ld:%02ld", total / 3600, (total / 60) % 60,
                  total % 60);
  } else {
    std::snprintf(buf, sizeof(buf), "%ld:%02ld", total / 60, total % 60);
  }
  return buf;
}

}  // namespace

Progress::Progress(std::string label, uint64_t total, std::string unit)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      tty_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_print_(start_) {}

Progress::~Progress() { Finish(); }

void Progress::SetPlainInterval(double seconds) { g_plain_interval_s = seconds; }

std::string Progress::FormatLine(const std::string& label, uint64_t done, uint64_t total,
                                 const std::string& unit, double elapsed_s) {
  const double rate = elapsed_s > 0 ? static_cast<double>(done) / elapsed_s : 0.0;
  char buf[256];
  std::string line = label + ": " + std::to_string(done);
  if (total > 0) line += "/" + std::to_string(total);
  line += " " + unit;
  if (total > 0) {
    std::snprintf(buf, sizeof(buf), " (%.0f%%)", 100.0 * static_cast<double>(done) /
                                                     static_cast<double>(total));
    line += buf;
  }
  std::snprintf(buf, sizeof(buf), ", %.3g/s", rate);
  line += buf;
  if (total > 0 && done < total && rate > 0) {
    line += ", ETA " + FormatDuration(static_cast<double>(total - done) / rate);
  } else {
    line += ", " + FormatDuration(elapsed_s) + " elapsed";
  }
  return line;
}

void Progress::Add(uint64_t n) {
  std::lock_guard<std::mutex> lock(mutex_);
  done_ += n;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_print_).count();
  if ((tty_ && since >= 0.1) || (!tty_ && since >= g_plain_interval_s.load())) {
    last_print_ = now;
    Print(false);
  }
}

void Progress::Finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (finished_) return;
  finished_ = true;
  Print(true);
}

void Progress::Print(bool final) {
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const std::string line = FormatLine(label_, done_, total_, unit_, elapsed);
  if (tty_) {
    std::fprintf(stderr, "\r\033[K%s%s", line.c_str(), final ? "\n" : "");
    std::fflush(stderr);
  } else {
    spdlog::info("{}", line);
  }
}

}  // namespace percept
