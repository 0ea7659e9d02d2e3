#include "ThreadPriority.h"

#if defined(__linux__)
#include <cerrno>
#include <sys/resource.h>
#include <unistd.h>
#endif

namespace motiontf::gui {

void lowerThisThreadPriority(int nice) {
#if defined(__linux__)
  const id_t self = id_t(gettid());  // PRIO_PROCESS with a thread id: that thread alone (Linux)
  errno = 0;
  const int now = getpriority(PRIO_PROCESS, self);
  if (errno == 0 && now < nice) setpriority(PRIO_PROCESS, self, nice);
#else
  (void)nice;
#endif
}

} // namespace motiontf::gui
