#pragma once
// fn(0) ... fn(count - 1) on up to one thread per core, each thread taking
// the next index in turn. The first exception stops the taking of new
// indices and is rethrown here once every thread has finished; fn must be
// safe to run for different indices at once.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace motiontf {

template <typename Fn>
void parallelFor(std::size_t count, Fn&& fn) {
  const unsigned threads = unsigned(std::min<std::size_t>(std::max(1u, std::thread::hardware_concurrency()), count));
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  std::exception_ptr failure;
  std::mutex failureMutex;
  auto work = [&] {
    try {
      for (std::size_t i; !stop && (i = next++) < count;) fn(i);
    } catch (...) {
      stop = true;
      const std::lock_guard lock(failureMutex);
      if (!failure) failure = std::current_exception();
    }
  };
  {
    std::vector<std::jthread> pool;
    for (unsigned k = 1; k < threads; ++k) pool.emplace_back(work);
    work();  // this thread takes its share
  }
  if (failure) std::rethrow_exception(failure);
}

} // namespace motiontf
