#pragma once
#include <filesystem>
#include <string>

namespace motiontf::app {

struct InfoArgs {
  std::filesystem::path path;
  bool json = false;
  bool load = false;          // also load the selected cine and describe the 4D image
  std::string series;         // UID or number; default: the best cine stack
};

// Returns the process exit code: 0 fine, 2 input refused.
int runInfo(const InfoArgs& args);

} // namespace motiontf::app
