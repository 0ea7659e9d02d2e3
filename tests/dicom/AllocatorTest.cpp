// The allocator's tuning (dicom/Allocator.h): the volume-sized blocks a
// phase pair frees are there for the next pair, their pages already
// faulted in, on the main thread and on a worker. The blocks come from
// malloc, as the OpenCL runtime's buffers do (operator new would also
// advise them into huge pages).
#include "Allocator.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <thread>

#include <sys/resource.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace {

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__) || !defined(__GLIBC__)
constexpr bool kTuned = false;  // sanitizers keep their own allocator
#else
constexpr bool kTuned = true;
#endif

long minorFaults() {
  rusage r{};
  getrusage(RUSAGE_THREAD, &r);
  return r.ru_minflt;
}

// Blocks written whole, then freed: the compiler may not leave them out.
void writeAndFree(int count, std::size_t bytes) {
  void* p[4] = {};
  for (int i = 0; i < count; ++i) {
    p[i] = std::malloc(bytes);
    ASSERT_NE(p[i], nullptr);
    std::memset(p[i], i + 1, bytes);
    asm volatile("" : : "g"(p[i]) : "memory");
  }
  for (int i = 0; i < count; ++i) std::free(p[i]);
}

// One "pair": four 24 MiB buffers. Returns the page faults of the third
// pair, after two have freed theirs.
long faultsOfAThirdPair() {
  constexpr std::size_t kBytes = std::size_t(24) << 20;
  writeAndFree(4, kBytes);
  writeAndFree(4, kBytes);
  const long before = minorFaults();
  writeAndFree(4, kBytes);
  return minorFaults() - before;
}

} // namespace

// glibc's arenas so far: malloc_info lists one <heap> per arena.
int arenas() {
#if !defined(__GLIBC__)
  return 1;
#else
  char* text = nullptr;
  std::size_t size = 0;
  FILE* f = open_memstream(&text, &size);
  if (!f) return -1;
  malloc_info(0, f);
  std::fclose(f);
  int n = 0;
  for (const char* p = text; (p = std::strstr(p, "<heap nr=")); ++p) ++n;
  std::free(text);
  return n;
#endif
}

TEST(Allocator, ThePairsBuffersFreedAreReusedWithoutFreshPageFaults) {
  if (!kTuned) GTEST_SKIP() << "no glibc allocator to tune in this build";
  // The program tunes the allocator before it starts a thread (main.cpp);
  // arenas that other threads made before it keep glibc's defaults, and a
  // worker may be handed one of them.
  if (arenas() > 1) GTEST_SKIP() << "other tests' threads made " << arenas() << " arenas before the tuning: run this test in a process of its own, as ctest does";
  motiontf::tuneAllocatorForLargeBlocks();
  // Fresh 4 KiB pages would be 24 576 faults; glibc's defaults hand the
  // freed top of the heap back and fault about half or all of them again.
  EXPECT_LT(faultsOfAThirdPair(), 256) << "on the main thread";
  long worker = -1;
  std::thread([&] { worker = faultsOfAThirdPair(); }).join();
  EXPECT_LT(worker, 256) << "on a worker thread";
  motiontf::releaseFreedMemory();
}
