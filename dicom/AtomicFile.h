#pragma once
// Files and folders that appear whole or not at all: written under a
// temporary name beside the target (the same file system) and renamed into
// place once complete. On failure the temporary is removed, the target is
// left as it was, and the error names the target.
#include <filesystem>
#include <functional>

namespace motiontf {

// A unique name beside `target` for its temporary: hidden (folder scans skip
// it), and naming the writing machine and process, ".NAME.partial-HOST-PID-RANDOM"
// (writeFileAtomically adds NAME's extension to it).
std::filesystem::path temporaryBeside(const std::filesystem::path& target);

// Removes the temporaries of `target` written on this machine by a process
// that has ended (a killed writer leaves its temporary behind); those of live
// writers, and any written elsewhere, stay.
// Both writers below call it first.
void removeAbandonedTemporaries(const std::filesystem::path& target);

// `write` fills the file at the path it is given (beside the target, ending
// in its extension) and returns false (or
// throws) on failure. Throws std::runtime_error "TARGET: could not be written ...".
void writeFileAtomically(const std::filesystem::path& target, const std::function<bool(const std::filesystem::path&)>& write);

// `fill` writes into the (new, empty) folder it is given. An empty folder
// at `target` is replaced; a non-empty one is refused.
void writeFolderAtomically(const std::filesystem::path& target, const std::function<void(const std::filesystem::path&)>& fill);

} // namespace motiontf
