// A small process-wide pool of reusable buffers (private to the module):
// Acquire hands out a kept object or a new one, Release keeps up to `keep`
// of them, so repeated detections reuse memory instead of paging in fresh
// zeroed pages.
#pragma once

#include <cstddef>
#include <memory>
#include <mutex>
#include <vector>

namespace percept::recognition2d::internal {

template <typename T>
class Pool {
 public:
  explicit Pool(size_t keep) : keep_(keep) {}

  std::unique_ptr<T> Acquire() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (free_.empty()) return std::make_unique<T>();
    std::unique_ptr<T> t = std::move(free_.back());
    free_.pop_back();
    return t;
  }

  void Release(std::unique_ptr<T> t) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (free_.size() < keep_) free_.push_back(std::move(t));
  }

 private:
  size_t keep_;
  std::mutex mutex_;
  std::vector<std::unique_ptr<T>> free_;
};

}  // namespace percept::recognition2d::internal
