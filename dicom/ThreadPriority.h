#pragma once
// Work threads below the thread that serves the user: on two cores the
// flow, the import, the ray caster's compiler and the frames would otherwise
// hold both cores while a window's GUI thread waits to show a frame. A
// thread calls this first; on Linux threads keep their own nice value and
// pass it on to the threads they create (OpenCL's pool included, when the
// device is opened from such a thread). Elsewhere it does nothing.
namespace motiontf {

// Sets the calling thread's nice value to the main thread's plus `below`
// (at most 19), unless it is already there or lower in priority. An
// unprivileged process cannot raise it again. 10 by default: the GUI thread
// then weighs about ten times a work thread (1024 against 110), and a woken
// GUI thread is owed time, so preempts, more often than at 5 (335).
// Opening SCD0000101 with the flow in the background, eighteen runs each,
// alternating: the GUI thread blocked over 16 ms in two at 10, in eight at 5
// (docs/BENCHMARKS.md). A short time slice asked for
// by askForShortTimeSlices() (inherited from the thread that started this
// one) goes back to the scheduler's default.
void lowerThisThreadPriority(int below = 10);

// For the thread that serves the user, before it starts others: asks the
// scheduler for short time slices (0.2 ms; Linux 6.12 and later take a
// requested slice for ordinary threads and let a woken task with a shorter
// slice preempt the running one at once; earlier kernels accept and ignore
// it). With both cores busy with the flow, a woken GUI thread otherwise
// waits for the rest of the running worker's slice (1.4 ms here), noticed
// only at the next scheduler tick, at each wake-up. Its share of the
// processor does not change, only how soon it runs. Threads it starts
// inherit the request (the GL driver's, Qt's); lowerThisThreadPriority()
// drops it for work threads. Returns whether the kernel took it; elsewhere
// it does nothing and returns false.
bool askForShortTimeSlices();

} // namespace motiontf
