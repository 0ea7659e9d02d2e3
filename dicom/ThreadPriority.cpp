#include "ThreadPriority.h"

#if defined(__linux__)
#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>
#endif

namespace motiontf {

#if defined(__linux__)
namespace {

// struct sched_attr of sched_setattr(2); glibc 2.36 has no wrapper.
struct SchedAttr {
  std::uint32_t size;
  std::uint32_t policy;
  std::uint64_t flags;
  std::int32_t nice;
  std::uint32_t priority;
  std::uint64_t runtime, deadline, period;  // runtime: the time slice asked for (ns), 0 = the default
  std::uint32_t utilMin, utilMax;
};
static_assert(sizeof(SchedAttr) == 56, "struct sched_attr, SCHED_ATTR_SIZE_VER1");

constexpr std::uint64_t kKeepPolicy = 0x08;  // SCHED_FLAG_KEEP_POLICY
constexpr std::uint64_t kShortSliceNs = 200000;

bool setSlice(std::uint64_t ns, int nice) {
  SchedAttr a{};
  a.size = sizeof a;
  a.flags = kKeepPolicy;
  a.nice = nice;
  a.runtime = ns;
  return syscall(SYS_sched_setattr, 0, &a, 0u) == 0;
}

std::uint64_t currentSlice() {
  SchedAttr a{};
  if (syscall(SYS_sched_getattr, 0, &a, unsigned(sizeof a), 0u) != 0) return 0;
  return a.runtime;  // the thread's slice (6.12 and later; 0 before)
}

} // namespace
#endif

bool askForShortTimeSlices() {
#if defined(__linux__)
  errno = 0;
  const int nice = getpriority(PRIO_PROCESS, 0);
  if (errno != 0) return false;
  return setSlice(kShortSliceNs, nice) && currentSlice() == kShortSliceNs;
#else
  return false;
#endif
}

void lowerThisThreadPriority(int below) {
#if defined(__linux__)
  // Linux keeps a nice value per thread: PRIO_PROCESS with the process id
  // names the main thread (a Qt program's GUI thread), with 0 the caller.
  errno = 0;
  const int main = getpriority(PRIO_PROCESS, id_t(getpid()));
  if (errno != 0) return;
  errno = 0;
  const int now = getpriority(PRIO_PROCESS, 0);
  if (errno != 0) return;
  const int want = std::min(19, main + std::max(0, below));
  if (now < want) (void)setpriority(PRIO_PROCESS, 0, want);
  if (currentSlice() == kShortSliceNs) (void)setSlice(0, std::max(now, want));  // inherited from the GUI thread
#else
  (void)below;
#endif
}

} // namespace motiontf
