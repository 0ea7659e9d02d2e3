#include "ThreadPriority.h"

#if defined(__linux__)
#include <algorithm>
#include <cerrno>
#include <sys/resource.h>
#include <unistd.h>
#endif

namespace motiontf {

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
#else
  (void)below;
#endif
}

} // namespace motiontf
