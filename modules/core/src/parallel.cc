#include "percept/core/parallel.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace percept {

int ResolveThreads(int requested, size_t n) {
  int t = requested > 0 ? requested : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (n < static_cast<size_t>(t)) t = static_cast<int>(std::max<size_t>(1, n));
  return t;
}

Status ParallelFor(size_t n, int threads, const std::function<Status(size_t, int)>& fn) {
  if (n == 0) return Status::Ok();
  threads = std::max(1, std::min<int>(threads, static_cast<int>(n)));
  if (threads == 1) {
    for (size_t i = 0; i < n; ++i) PERCEPT_RETURN_IF_ERROR(fn(i, 0));
    return Status::Ok();
  }
  std::atomic<size_t> next{0};
  std::atomic<bool> stop{false};
  std::mutex mutex;
  Status first_error;
  std::exception_ptr first_exception;
  auto worker = [&](int w) {
    while (!stop.load()) {
      const size_t i = next.fetch_add(1);
      if (i >= n) return;
      try {
        Status s = fn(i, w);
        if (!s.ok()) {
          std::lock_guard<std::mutex> lock(mutex);
          if (first_error.ok()) first_error = s;
          stop = true;
        }
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex);
        if (!first_exception) first_exception = std::current_exception();
        stop = true;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < threads; ++w) pool.emplace_back(worker, w);
  worker(0);
  for (auto& t : pool) t.join();
  if (first_exception) std::rethrow_exception(first_exception);
  return first_error;
}

}  // namespace percept
