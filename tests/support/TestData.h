#pragma once
// Where the real data and peer tools are, and scratch folders for tests.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <random>
#include <string>

namespace motiontf::test {

// A ThreadSanitizer build runs several times slower: waits in the GUI tests stretch by this.
#ifdef __SANITIZE_THREAD__
constexpr int kSlowdown = 8;
#else
constexpr int kSlowdown = 1;
#endif

// A test that checks both backends runs only the reference where the machine
// has no OpenCL device. This marks it skipped, with the reason, instead of
// letting it pass as if both were checked; its reference checks still run
// and can still fail (a failure outranks the skip).
inline void openCLHalfSkipped(const std::string& why) {
  ::testing::internal::AssertHelper(::testing::TestPartResult::kSkip, __FILE__, __LINE__, ("the OpenCL half did not run: " + why).c_str()) =
      ::testing::Message();
}

inline std::filesystem::path sharedData() { return std::filesystem::path(MOTIONTF_SHARED_DATA); }
inline std::filesystem::path sunnybrook(const std::string& id) {
  return sharedData() / "sunnybrook_scd_sax" / "final_data" / "dicoms" / id;
}
inline std::filesystem::path pydicomFiles() { return sharedData() / "pydicom_testfiles" / "src" / "pydicom" / "data" / "test_files"; }
inline std::filesystem::path nibabelFiles() { return sharedData() / "nibabel_testfiles" / "nibabel" / "nicom" / "tests" / "data"; }

// Skips the test, saying why, when a real-data folder is absent.
#define MOTIONTF_REQUIRE_PATH(p)                                                                  \
  do {                                                                                            \
    if (!std::filesystem::exists(p)) GTEST_SKIP() << "real data not found at " << (p).string()   \
                                                  << " (tests that need ../shared/data skip)";    \
  } while (0)

// A fresh folder under the system temp dir, removed at scope end.
struct ScratchDir {
  std::filesystem::path path;
  ScratchDir() {
    std::random_device rd;
    path = std::filesystem::temp_directory_path() / ("motiontf-test-" + std::to_string(rd()) + std::to_string(rd()));
    std::filesystem::create_directories(path);
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
};

// Runs a shell command, returns (exit status, stdout).
inline std::pair<int, std::string> runCommand(const std::string& cmd) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return {-1, out};
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  int st = pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

inline std::string shellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += (c == '\'') ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

} // namespace motiontf::test
