#pragma once
// Shared by the fuzz targets: a scratch folder of this process, where an input
// becomes the files the code under test reads, emptied before every input.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <system_error>
#include <unistd.h>
#include <vector>

namespace motiontf::fuzz {

// Inputs that hold several files separate them with this line (tools/fuzz/seeds.sh
// builds the seeds that way, and the mutator keeps or breaks it like any bytes).
inline constexpr std::string_view kFileSeparator = "\n--motiontf-file--\n";

inline const std::filesystem::path& scratchFolder() {
  static const std::filesystem::path folder = [] {
    std::filesystem::path base = std::filesystem::exists("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path();
    if (const char* tmp = std::getenv("MOTIONTF_FUZZ_SCRATCH")) base = tmp;
    static std::string pattern = (base / "motiontf-fuzz-XXXXXX").string();
    if (!mkdtemp(pattern.data())) std::abort();
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(pattern, ec);
    });
    return std::filesystem::path(pattern);
  }();
  return folder;
}

inline void emptyScratch() {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(scratchFolder(), ec))
    std::filesystem::remove_all(entry.path(), ec);
}

inline std::filesystem::path writeScratchFile(const std::string& name, std::string_view bytes) {
  const auto path = scratchFolder() / name;
  std::ofstream(path, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size()));
  return path;
}

// The pieces of an input cut at each separator, at most `maxPieces` (the last keeps the rest).
inline std::vector<std::string_view> splitFiles(std::string_view input, std::size_t maxPieces) {
  std::vector<std::string_view> pieces;
  while (pieces.size() + 1 < maxPieces) {
    const auto at = input.find(kFileSeparator);
    if (at == std::string_view::npos) break;
    pieces.push_back(input.substr(0, at));
    input.remove_prefix(at + kFileSeparator.size());
  }
  pieces.push_back(input);
  return pieces;
}

} // namespace motiontf::fuzz
