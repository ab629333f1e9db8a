// A batch of independent plants advanced together: parallel_for splits the indices 0..count-1
// across threads (the calling thread is one of them), each index taken by exactly one thread,
// so work on index i may use state that belongs to i alone (one Core per plant in
// advance_batch of _dynamics_core.cpp) without locks.
#pragma once

#include <algorithm>
#include <atomic>
#include <exception>
#include <thread>
#include <vector>

namespace softmpc::core {

// The number of threads `requested` resolves to for `count` items: at least 1, at most count;
// requested <= 0 means the machine's hardware concurrency.
inline int thread_count(int requested, int count) {
  int threads = requested > 0 ? requested : static_cast<int>(std::thread::hardware_concurrency());
  return std::max(1, std::min(threads, count));
}

// Calls work(i) once for every i in [0, count) on `threads` threads (thread_count), the
// indices handed out one at a time so that uneven items balance. The first exception a work
// item throws is rethrown here after every thread has finished.
template <typename Work>
void parallel_for(int count, int threads, const Work& work) {
  threads = thread_count(threads, count);
  std::atomic<int> next{0};
  std::exception_ptr failure;
  std::atomic<bool> failed{false};
  const auto run = [&]() {
    for (int i = next.fetch_add(1); i < count; i = next.fetch_add(1)) {
      try {
        work(i);
      } catch (...) {
        if (!failed.exchange(true)) failure = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(threads - 1));
  for (int t = 1; t < threads; ++t) pool.emplace_back(run);
  run();
  for (std::thread& thread : pool) thread.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace softmpc::core
