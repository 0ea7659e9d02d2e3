#pragma once
// The viewer's GUI thread must win the processor whenever it has work: on
// two cores the flow, the import and the ray caster's worker threads would
// otherwise hold both while it waits to show a frame. Each of them calls
// this first; on Linux threads keep their own nice value and pass it on to
// the threads they create (OpenCL's pool included, when the device is opened
// from such a thread). Elsewhere it does nothing.
namespace motiontf::gui {

// Raises the calling thread's nice value to at least `nice` (a lower
// priority; an unprivileged process cannot raise it again).
void lowerThisThreadPriority(int nice = 5);

} // namespace motiontf::gui
