#include "hybridmap/util/threading.h"

#include <algorithm>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace hybridmap {

int ResolveNumThreads(int threads) {
  if (threads > 0) return threads;
  const unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

void ParallelFor(int64_t begin, int64_t end, int threads,
                 const std::function<void(int64_t, int64_t, int)>& fn) {
  const int64_t n = end - begin;
  if (n <= 0) return;
  const int num_threads = static_cast<int>(std::min<int64_t>(ResolveNumThreads(threads), n));
  if (num_threads == 1) {
    fn(begin, end, 0);
    return;
  }
  std::exception_ptr error;
  std::mutex mutex;
  std::vector<std::thread> workers;
  workers.reserve(num_threads);
  for (int t = 0; t < num_threads; ++t) {
    const int64_t chunk_begin = begin + n * t / num_threads;
    const int64_t chunk_end = begin + n * (t + 1) / num_threads;
    workers.emplace_back([&, chunk_begin, chunk_end, t] {
      try {
        fn(chunk_begin, chunk_end, t);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex);
        if (!error) error = std::current_exception();
      }
    });
  }
  for (std::thread& w : workers) w.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace hybridmap
