#pragma once
// On-disk cache of study motion, keyed by the series and the flow
// parameters. It lives in a cache folder of its own ($MOTIONTF_CACHE_DIR, else
// $XDG_CACHE_HOME/motiontf, else ~/.cache/motiontf), never beside the user's
// data, and holds no identity: entries are named by a hash of the Series
// Instance UID and the parameters, and contain only the field.
#include "LucasKanade3D.h"
#include "MotionEstimation.h"

#include <filesystem>
#include <optional>
#include <string>

namespace motiontf::flow {

std::filesystem::path motionCacheRoot();

class MotionCache {
public:
  explicit MotionCache(std::filesystem::path root = motionCacheRoot());
  // The entry folder for a series and parameters.
  std::filesystem::path entry(const std::string& seriesInstanceUid, const FlowParams& params) const;
  // A cached result whose geometry matches `cine`, or nothing (missing,
  // damaged or different: never an error).
  std::optional<MotionResult> load(const Cine4D& cine, const FlowParams& params) const;
  // Written under a temporary name and renamed, so a reader never sees half an entry.
  void store(const Cine4D& cine, const FlowParams& params, const MotionResult& result) const;

private:
  std::filesystem::path root_;
};

// estimateMotion through the cache: reused when present, computed and stored otherwise.
MotionResult cachedMotion(const Cine4D& cine, const FlowParams& params, Progress& progress = Progress::none(),
                          bool* fromCache = nullptr, const MotionCache& cache = MotionCache());

} // namespace motiontf::flow
