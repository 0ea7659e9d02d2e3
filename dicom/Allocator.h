#pragma once
// Volumes, fields and frames are allocated by the megabyte, and each new
// block of memory is faulted in page by page when first written: for a
// 60 MB volume, 15 000 faults of 4 KiB. Blocks of 8 MiB and more are
// advised into transparent huge pages (2 MiB; Linux's MADV_HUGEPAGE, which
// the kernel is free to ignore), 512 times fewer faults. This is what
// glibc's own glibc.malloc.hugetlb=1 tunable does, which a program cannot
// set for itself once started. The program's operator new does the
// advising (Allocator.cpp); sanitizer builds keep their own.
//
// glibc's mmap threshold is left to adapt (a block freed raises it, so
// later blocks of that size come from the heap and are reused): fixed at
// 1 MiB, every volume-sized block would be mapped and unmapped afresh, and
// the flow of a real study took 2.2 times as long (docs/BENCHMARKS.md).
//
// Call once, first thing in main.

namespace motiontf {

void adviseHugePagesForLargeBlocks();

} // namespace motiontf
