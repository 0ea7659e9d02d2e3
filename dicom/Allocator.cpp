#include "Allocator.h"

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>

#if defined(__linux__)
#include <sys/mman.h>
#endif
#if defined(__GLIBC__)
#include <malloc.h>
#endif

// Sanitizer builds keep their own operator new.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define MOTIONTF_SANITIZED
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define MOTIONTF_SANITIZED
#endif
#endif
#if defined(__linux__) && defined(MADV_HUGEPAGE) && !defined(MOTIONTF_SANITIZED)
#define MOTIONTF_ADVISING_NEW
#endif

namespace motiontf {
namespace {

std::atomic<bool> adviseHugePages{false};

} // namespace

void tuneAllocatorForLargeBlocks() {
  adviseHugePages.store(true, std::memory_order_relaxed);
#if defined(__GLIBC__) && !defined(MOTIONTF_SANITIZED)
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_ARENA_MAX, 1);
#endif
}

void releaseFreedMemory() {
#if defined(__GLIBC__) && !defined(MOTIONTF_SANITIZED)
  malloc_trim(0);
#endif
}

} // namespace motiontf

#if defined(MOTIONTF_ADVISING_NEW)
// The replaceable global operator new (the array and nothrow forms call it;
// every delete frees with free(), as the default ones do): malloc, and for a
// block of 8 MiB or more the whole 2 MiB pages inside it advised before any
// of them is written.
void* operator new(std::size_t bytes) {
  if (bytes == 0) bytes = 1;
  void* p;
  while (!(p = std::malloc(bytes))) {
    const std::new_handler h = std::get_new_handler();
    if (!h) throw std::bad_alloc();
    h();
  }
  constexpr std::uintptr_t kHuge = std::uintptr_t(2) << 20;
  if (bytes >= 4 * kHuge && motiontf::adviseHugePages.load(std::memory_order_relaxed)) {
    const auto a = reinterpret_cast<std::uintptr_t>(p);
    const std::uintptr_t lo = (a + kHuge - 1) & ~(kHuge - 1), hi = (a + bytes) & ~(kHuge - 1);
    if (hi > lo) madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);
  }
  return p;
}
#endif
