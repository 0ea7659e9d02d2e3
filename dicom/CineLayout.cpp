#include "CineLayout.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>
#include <sstream>

namespace motiontf::dicom {
namespace {

std::string describe(const ImageRecord& r) {
  std::string s = r.path.string();
  if (r.format.numberOfFrames > 1) s += " (frame " + std::to_string(r.frameIndex + 1) + ")";
  return s;
}

std::string mm(double v, int decimals = 2) {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(decimals);
  o << v;
  return o.str();
}

using Vec3 = std::array<double, 3>;
double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

// A pixel of a metre is no image of a body: larger spacings are damage.
constexpr double kMaxPixelSpacingMm = 1000;


} // namespace

namespace {

// A number in a file such as /proc/meminfo's "MemTotal: 16318096 kB" or cgroup's memory.max.
std::uint64_t firstNumber(const std::string& path, const std::string& key = {}) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (!key.empty() && line.rfind(key, 0) != 0) continue;
    const auto at = line.find_first_of("0123456789");
    if (at == std::string::npos) return 0;  // "max": no limit
    return std::strtoull(line.c_str() + at, nullptr, 10) * (line.find("kB") != std::string::npos ? 1024 : 1);
  }
  return 0;
}

} // namespace

MemoryLimit studyMemoryLimit() {
  if (const char* forced = std::getenv("MOTIONTF_MEMORY_LIMIT_MB"); forced && *forced) {
    const double mb = std::atof(forced);
    if (mb > 0 && mb < 1e12) return {std::uint64_t(mb * 1024 * 1024), "set by MOTIONTF_MEMORY_LIMIT_MB"};
  }
  const std::uint64_t physical = firstNumber("/proc/meminfo", "MemTotal:");
  // cgroup v2: the tightest memory.max from this process's own group up to the root.
  std::uint64_t group = 0;
  {
    std::ifstream self("/proc/self/cgroup");
    std::string line;
    while (std::getline(self, line))
      if (line.rfind("0::", 0) == 0) {
        for (std::filesystem::path g = line.substr(3);; g = g.parent_path()) {
          const std::uint64_t max = firstNumber((std::filesystem::path("/sys/fs/cgroup") / g.relative_path() / "memory.max").string());
          if (max && (!group || max < group)) group = max;
          if (g.empty() || g == g.root_path()) break;
        }
      }
  }
  if (!group) group = firstNumber("/sys/fs/cgroup/memory/memory.limit_in_bytes");        // cgroup v1
  if (group >= (std::uint64_t(1) << 60)) group = 0;                                      // v1's "unlimited"
  const bool byGroup = group && (!physical || group < physical);
  const std::uint64_t total = byGroup ? group : physical;
  if (!total) return {0, "this machine's memory is unknown"};
  return {total / 4 * 3, std::string("three quarters of ") + (byGroup ? "this control group's " : "this machine's ") +
                             std::to_string((total + (1u << 29)) >> 30) + " GiB"};
}

CineLayout analyseCine(const std::vector<ImageRecord>& images, const LayoutLimits& limits) {
  CineLayout L;
  auto fail = [&L](std::string s) {
    L.usable = false;
    L.problem = std::move(s);
    return L;
  };
  if (images.empty()) return fail("the series has no images.");

  const ImageRecord& first = images.front();
  L.rows = first.format.rows;
  L.columns = first.format.columns;

  // --- geometry tags present and consistent -------------------------------
  for (const auto& r : images) {
    if (!r.orientation) return fail(describe(r) + " has no Image Orientation (Patient) (0020,0037), so its slice direction is unknown.");
    if (!r.positionMm) return fail(describe(r) + " has no Image Position (Patient) (0020,0032), so its slice position is unknown.");
  }
  const auto& o = *first.orientation;
  Vec3 rowDir{o[0], o[1], o[2]}, colDir{o[3], o[4], o[5]};
  if (std::abs(std::sqrt(dot(rowDir, rowDir)) - 1) > kOrientationTolerance ||
      std::abs(std::sqrt(dot(colDir, colDir)) - 1) > kOrientationTolerance ||
      std::abs(dot(rowDir, colDir)) > kOrientationTolerance)
    return fail(describe(first) + " has an Image Orientation (Patient) whose row and column directions are not orthogonal unit vectors.");
  Vec3 n = cross(rowDir, colDir);
  const double nn = std::sqrt(dot(n, n));
  for (auto& c : n) c /= nn;
  L.orientation = o;
  L.normal = n;

  for (const auto& r : images) {
    if (r.format.rows != L.rows || r.format.columns != L.columns)
      return fail("the series mixes image sizes: " + describe(first) + " is " + std::to_string(L.columns) + " x " +
                  std::to_string(L.rows) + " but " + describe(r) + " is " + std::to_string(r.format.columns) + " x " +
                  std::to_string(r.format.rows) + ".");
    for (int k = 0; k < 6; ++k)
      if (std::abs((*r.orientation)[k] - o[k]) > kOrientationTolerance)
        return fail("the series mixes slice orientations (" + describe(first) + " and " + describe(r) +
                    " differ), so it is not one stack.");
    if (r.format.samplesPerPixel != 1)
      return fail(describe(r) + " has " + std::to_string(r.format.samplesPerPixel) +
                  " samples per pixel; a cine stack needs greyscale images.");
    if (r.format.bitsAllocated != first.format.bitsAllocated || r.format.pixelSigned != first.format.pixelSigned)
      return fail("the series mixes pixel formats (" + describe(first) + " and " + describe(r) + ").");
  }

  if (!first.pixelSpacingMm)
    return fail(describe(first) + " has no Pixel Spacing (0028,0030), so the image has no physical size.");
  L.pixelSpacingMm = *first.pixelSpacingMm;
  if (!(L.pixelSpacingMm[0] > 0 && L.pixelSpacingMm[1] > 0))
    return fail(describe(first) + " has a Pixel Spacing that is not positive.");
  if (!(L.pixelSpacingMm[0] <= kMaxPixelSpacingMm && L.pixelSpacingMm[1] <= kMaxPixelSpacingMm))
    return fail(describe(first) + " has a Pixel Spacing over " + std::to_string(int(kMaxPixelSpacingMm)) + " mm, which no scanner's pixel has.");
  for (const auto& r : images) {
    if (!r.pixelSpacingMm) return fail(describe(r) + " has no Pixel Spacing (0028,0030).");
    for (int k = 0; k < 2; ++k)
      if (std::abs((*r.pixelSpacingMm)[k] - L.pixelSpacingMm[k]) > kPixelSpacingRelTolerance * L.pixelSpacingMm[k])
        return fail("the series mixes pixel spacings (" + describe(first) + " and " + describe(r) + ").");
  }

  // --- slice positions: IPP projected on the normal (not Slice Location) ---
  std::vector<int> order(images.size());
  std::iota(order.begin(), order.end(), 0);
  std::vector<double> along(images.size());
  for (size_t i = 0; i < images.size(); ++i) along[i] = dot(*images[i].positionMm, n);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return along[a] < along[b]; });

  std::vector<std::vector<int>> positions;
  for (size_t k = 0; k < order.size(); ++k) {
    if (k == 0 || along[order[k]] - along[order[k - 1]] > kSamePositionToleranceMm) positions.emplace_back();
    positions.back().push_back(order[k]);
  }
  L.slicePositions = int(positions.size());
  for (const auto& p : positions) {
    double sum = 0;
    for (int i : p) sum += along[i];
    L.positionAlongNormalMm.push_back(sum / double(p.size()));
  }

  // Most common phase count: what the series was meant to have.
  std::map<size_t, int> counts;
  for (const auto& p : positions) counts[p.size()]++;
  size_t typical = std::max_element(counts.begin(), counts.end(), [](auto& a, auto& b) {
                     return a.second < b.second || (a.second == b.second && a.first < b.first);
                   })->first;
  L.phases = int(typical);

  // --- trigger times --------------------------------------------------------
  L.triggerTimesPresent = std::all_of(images.begin(), images.end(), [](auto& r) { return r.triggerTimeMs.has_value(); });
  bool anyTrigger = std::any_of(images.begin(), images.end(), [](auto& r) { return r.triggerTimeMs.has_value(); });
  for (const auto& r : images)
    if (r.triggerTimeMs) {
      L.triggerMinMs = std::min(L.triggerMinMs.value_or(*r.triggerTimeMs), *r.triggerTimeMs);
      L.triggerMaxMs = std::max(L.triggerMaxMs.value_or(*r.triggerTimeMs), *r.triggerTimeMs);
    }

  // Trigger Time is the delay after the R wave: a value outside any cardiac
  // cycle (0 to 10 s) is damage, and then none orders the phases or gives
  // the heart rate; instance numbers order them instead.
  constexpr double kLongestCycleMs = 10000;
  std::string triggerWarning;
  for (const auto& r : images)
    if (r.triggerTimeMs && !(*r.triggerTimeMs >= 0 && *r.triggerTimeMs <= kLongestCycleMs)) {
      triggerWarning = "the Trigger Time of " + describe(r) + " is " +
                       (std::abs(*r.triggerTimeMs) < 1e9 ? mm(*r.triggerTimeMs, 0) : std::string(*r.triggerTimeMs > 0 ? "over 10^9" : "under -10^9")) +
                       " ms, outside any cardiac cycle (0 to 10 s); the phases are ordered by instance number and the heart rate is not known.";
      L.triggerTimesPresent = false;
      L.triggerMinMs.reset(), L.triggerMaxMs.reset();
      break;
    }

  // In-plane alignment: ITK images cannot hold a sheared stack.
  const Vec3 p0 = *images[positions.front().front()].positionMm;
  for (const auto& p : positions) {
    const auto& r = images[p.front()];
    Vec3 d{(*r.positionMm)[0] - p0[0], (*r.positionMm)[1] - p0[1], (*r.positionMm)[2] - p0[2]};
    double dx = dot(d, rowDir), dy = dot(d, colDir);
    if (std::abs(dx) > 0.1 * L.pixelSpacingMm[1] || std::abs(dy) > 0.1 * L.pixelSpacingMm[0])
      return fail("the slice positions are not stacked along the slice normal: " + describe(r) + " is shifted in-plane by " +
                  mm(dx) + " mm, " + mm(dy) + " mm from " + describe(images[positions.front().front()]) + ".");
  }

  // --- phases within each position ------------------------------------------
  const bool useInstance = !L.triggerTimesPresent;
  std::string instanceWarning;
  if (useInstance) {
    bool allInstance = std::all_of(images.begin(), images.end(), [](auto& r) {
      return r.instanceNumber.has_value() || r.temporalPositionIndex.has_value() || r.format.numberOfFrames > 1;
    });
    if (!allInstance)
      return fail("the series has neither Trigger Time (0018,1060) nor Instance Number (0020,0013) on every image, so its phases cannot be ordered.");
    if (triggerWarning.empty())  // else that warning says why, and names the file
      instanceWarning = (anyTrigger ? "Trigger Time (0018,1060) is missing on some images; phases are ordered by Instance Number within each slice position."
                                    : "Trigger Time (0018,1060) is absent; phases are ordered by Instance Number within each slice position.");
  }
  auto phaseKey = [&](int i) {
    const auto& r = images[i];
    double t = useInstance ? 0.0 : *r.triggerTimeMs;
    int tpi = r.temporalPositionIndex.value_or(0);
    int inst = r.instanceNumber.value_or(0);
    return std::tuple<double, int, int, int>(t, useInstance ? tpi : 0, inst, r.frameIndex);
  };
  for (auto& p : positions) {
    std::stable_sort(p.begin(), p.end(), [&](int a, int b) { return phaseKey(a) < phaseKey(b); });
    for (size_t k = 1; k < p.size(); ++k) {
      const auto &a = images[p[k - 1]], &b = images[p[k]];
      bool same = useInstance ? (phaseKey(p[k - 1]) == phaseKey(p[k]))
                              : std::abs(*a.triggerTimeMs - *b.triggerTimeMs) < 1e-3;
      if (same)
        return fail("two images share one slice position and " + std::string(useInstance ? "instance number" : "trigger time") +
                    " (" + describe(a) + " and " + describe(b) + "), so the phases are ambiguous.");
    }
  }

  for (size_t k = 0; k < positions.size(); ++k)
    if (positions[k].size() != typical)
      return fail("slice position " + std::to_string(k + 1) + " of " + std::to_string(positions.size()) + " (at " +
                  mm(L.positionAlongNormalMm[k]) + " mm along the slice normal, e.g. " + describe(images[positions[k].front()]) +
                  ") has " + std::to_string(positions[k].size()) + " phases where the others have " + std::to_string(typical) + ".");
  if (typical < 2)
    return fail(positions.size() == 1 ? std::string("the series is a single image, not a cine.")
                                      : "the series has one image per slice position (" + std::to_string(positions.size()) +
                                            " positions), a static volume rather than a cine.");

  // --- spacing between positions --------------------------------------------
  if (positions.size() >= 2) {
    std::vector<double> steps;
    for (size_t k = 1; k < positions.size(); ++k) steps.push_back(L.positionAlongNormalMm[k] - L.positionAlongNormalMm[k - 1]);
    const double mean = (L.positionAlongNormalMm.back() - L.positionAlongNormalMm.front()) / double(steps.size());
    // Compare each step with the median step: one gap (a missing slice)
    // must be the step that is named, not its regular neighbours.
    std::vector<double> sorted = steps;
    std::nth_element(sorted.begin(), sorted.begin() + long(sorted.size() / 2), sorted.end());
    const double median = sorted[sorted.size() / 2];
    const double tol = std::max(0.05, 0.02 * median);
    size_t ref = 0;
    for (size_t k = 0; k < steps.size(); ++k)
      if (std::abs(steps[k] - median) <= tol) {
        ref = k;
        break;
      }
    for (size_t k = 0; k < steps.size(); ++k)
      if (std::abs(steps[k] - median) > tol)
        return fail("the slice positions are unevenly spaced: " + mm(steps[k]) + " mm between " +
                    describe(images[positions[k].front()]) + " and " + describe(images[positions[k + 1].front()]) + " but " +
                    mm(steps[ref]) + " mm between " + describe(images[positions[ref].front()]) + " and " +
                    describe(images[positions[ref + 1].front()]) + " (a missing slice?).");
    L.sliceSpacingMm = mean;
  } else {
    L.sliceSpacingFromHeader = true;
    if (first.spacingBetweenSlicesMm && *first.spacingBetweenSlicesMm > 0) {
      L.sliceSpacingMm = *first.spacingBetweenSlicesMm;
    } else if (first.sliceThicknessMm && *first.sliceThicknessMm > 0) {
      L.sliceSpacingMm = *first.sliceThicknessMm;
    } else {
      L.sliceSpacingMm = 1.0;
      L.warnings.push_back("single-slice cine without Slice Thickness or Spacing Between Slices; a 1 mm slice spacing is assumed.");
    }
  }

  // --- bounded memory ---------------------------------------------------------
  const long double bytes = (long double)L.rows * L.columns * positions.size() * typical * sizeof(float);
  if (bytes > (long double)limits.maxVoxelBytes)
    return fail("the series would need " + mm(double(bytes / (1024.0L * 1024 * 1024)), 1) + " GiB as a 4D float image, more than the " +
                mm(double(limits.maxVoxelBytes) / (1024.0 * 1024 * 1024), 1) + " GiB limit.");
  const long double study = bytes * kStudyBytesPerImageByte;
  if (limits.memory.bytes && study > (long double)limits.memory.bytes)
    return fail("the series would need about " + mm(double(study / (1024.0L * 1024 * 1024)), 2) +
                " GiB for its 4D image, motion and attributes, more than the " + mm(double(limits.memory.bytes) / (1024.0 * 1024 * 1024), 2) +
                " GiB a study may take here (" + limits.memory.why + "); load a cropped series or fewer phases, or use a machine with more memory.");

  L.recordIndex.assign(positions.size(), {});
  if (L.triggerTimesPresent) L.triggerTimeMs.assign(positions.size(), {});
  for (size_t k = 0; k < positions.size(); ++k) {
    L.recordIndex[k] = positions[k];
    if (L.triggerTimesPresent)
      for (int i : positions[k]) L.triggerTimeMs[k].push_back(*images[i].triggerTimeMs);
  }
  if (!triggerWarning.empty()) L.warnings.push_back(triggerWarning);
  if (!instanceWarning.empty()) L.warnings.push_back(instanceWarning);
  L.usable = true;
  return L;
}

} // namespace motiontf::dicom
