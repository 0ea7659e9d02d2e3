#include "AtomicFile.h"

#include <random>
#include <stdexcept>
#include <string>

namespace fs = std::filesystem;

namespace motiontf {

fs::path temporaryBeside(const fs::path& target) {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  return target.string() + ".partial-" + std::to_string(rng() % 1000000000ull);
}

void writeFileAtomically(const fs::path& target, const std::function<bool(const fs::path&)>& write) {
  const fs::path tmp = temporaryBeside(target);
  std::error_code ec;
  bool ok = false;
  try {
    ok = write(tmp);
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
  if (ok) fs::rename(tmp, target, ec);
  if (!ok || ec) {
    const std::string why = ec ? " (" + ec.message() + ")" : "";
    fs::remove(tmp, ec);
    throw std::runtime_error(target.string() + ": could not be written" + why);
  }
}

void writeFolderAtomically(const fs::path& target, const std::function<void(const fs::path&)>& fill) {
  std::error_code ec;
  if (fs::exists(target, ec) && !(fs::is_directory(target, ec) && fs::is_empty(target, ec)))
    throw std::runtime_error(target.string() + " already exists and is not empty; choose a new folder");
  const fs::path tmp = temporaryBeside(target);
  try {
    fs::create_directories(tmp);
    fill(tmp);
    if (fs::exists(target, ec)) fs::remove(target, ec);
    fs::rename(tmp, target);
  } catch (const fs::filesystem_error& e) {
    fs::remove_all(tmp, ec);
    throw std::runtime_error(target.string() + ": could not be written (" + e.code().message() + ")");
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}

} // namespace motiontf
