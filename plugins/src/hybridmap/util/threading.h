// Minimal thread helpers (std::thread; no global pool).
#pragma once

#include <cstdint>
#include <functional>

namespace hybridmap {

// threads <= 0 means "all hardware threads"; the result is >= 1.
int ResolveNumThreads(int threads);

// Splits [begin, end) into at most `threads` contiguous chunks and runs
// fn(chunk_begin, chunk_end, thread_index) on each, in parallel. The chunk
// boundaries depend only on the range and the thread count. An exception
// thrown by any chunk is rethrown (the first one) after all threads joined.
void ParallelFor(int64_t begin, int64_t end, int threads,
                 const std::function<void(int64_t, int64_t, int)>& fn);

}  // namespace hybridmap
