#include "percept/core/parallel.h"

#include <atomic>
#include <set>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

namespace percept {
namespace {

TEST(ParallelFor, VisitsEveryItemOnce) {
  for (int threads : {1, 2, 4, 7}) {
    std::vector<std::atomic<int>> hits(1000);
    std::atomic<int> max_worker{0};
    ASSERT_TRUE(ParallelFor(hits.size(), threads, [&](size_t i, int w) {
                  hits[i]++;
                  int m = max_worker.load();
                  while (w > m && !max_worker.compare_exchange_weak(m, w)) {
                  }
                  return Status::Ok();
                }).ok());
    for (auto& h : hits) ASSERT_EQ(h.load(), 1);
    EXPECT_LT(max_worker.load(), threads);
  }
}

TEST(ParallelFor, FirstErrorStopsTheLoop) {
  std::atomic<int> ran{0};
  Status s = ParallelFor(100000, 2, [&](size_t i, int) {
    ran++;
    return i == 10 ? FailedPrecondition("item 10 failed") : Status::Ok();
  });
  EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(s.message(), "item 10 failed");
  EXPECT_LT(ran.load(), 100000);
}

TEST(ParallelFor, ExceptionsPropagateAfterJoin) {
  EXPECT_THROW((void)ParallelFor(100, 2, [](size_t i, int) -> Status {
                 if (i == 3) throw std::runtime_error("boom");
                 return Status::Ok();
               }),
               std::runtime_error);
  EXPECT_TRUE(ParallelFor(0, 4, [](size_t, int) { return Internal("never"); }).ok());
}

TEST(ParallelFor, ResolveThreads) {
  EXPECT_EQ(ResolveThreads(3, 100), 3);
  EXPECT_EQ(ResolveThreads(8, 2), 2);
  EXPECT_EQ(ResolveThreads(4, 0), 1);
  EXPECT_GE(ResolveThreads(0, 1000), 1);
}

}  // namespace
}  // namespace percept
