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
// Freed blocks stay in the heap for the next ones of their size: blocks up
// to 256 MiB come from the heap (glibc's mmap threshold, fixed there), the
// heap's free top is not handed back to the system as it is freed (its
// trim threshold), and every thread allocates from the one heap (a
// thread's own arena holds at most 64 MiB and maps anything larger afresh;
// small blocks still come from each thread's cache without a lock). The
// flow allocates and frees the same volume-sized buffers at every phase
// pair, its own and the OpenCL runtime's, on threads of its own; handed
// back, each is faulted in afresh by the next pair. The two thresholds go
// together: the mmap threshold adapts only while neither is set, and a
// fixed small one maps and unmaps every volume (the flow 2.2 times as long,
// docs/BENCHMARKS.md). releaseFreedMemory() hands the free memory back once
// a long job is over.
//
// Call once, first thing in main.

namespace motiontf {

void tuneAllocatorForLargeBlocks();
// What the heap holds free goes back to the system (glibc's malloc_trim).
void releaseFreedMemory();

} // namespace motiontf
