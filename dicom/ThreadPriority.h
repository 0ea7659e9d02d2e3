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
// unprivileged process cannot raise it again.
void lowerThisThreadPriority(int below = 5);

} // namespace motiontf
