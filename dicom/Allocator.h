#pragma once
// Volumes, fields and frames are allocated and freed by the megabyte. glibc
// raises its mmap threshold to the largest block freed so far, so after the
// first freed volume the next ones come from the heap and, freed, stay
// resident there. A fixed threshold keeps every block of 1 MiB or more in
// its own mapping, returned to the system when freed. Call once, first
// thing in main.
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace motiontf {

inline void mapLargeBlocksApart() {
#if defined(__GLIBC__)
  mallopt(M_MMAP_THRESHOLD, 1 << 20);
#endif
}

} // namespace motiontf
