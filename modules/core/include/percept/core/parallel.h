// A minimal parallel loop: items 0..n-1 are handed out one at a time to
// `threads` workers (dynamic scheduling, so uneven items balance). The first
// non-OK status stops the hand-out and is returned; items already running
// finish. With threads <= 1 the loop runs on the calling thread.
#pragma once

#include <cstddef>
#include <functional>

#include "percept/core/status.h"

namespace percept {

// fn(i, worker) with worker in [0, threads): lets callers keep per-worker state.
Status ParallelFor(size_t n, int threads, const std::function<Status(size_t i, int worker)>& fn);

// The number of workers to use: `requested` (0 = all cores), at most `n`.
int ResolveThreads(int requested, size_t n);

}  // namespace percept
