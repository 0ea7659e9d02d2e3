#pragma once
// On-disk cache of study motion, keyed by the study's content and the flow
// parameters. It lives in a cache folder of its own ($MOTIONTF_CACHE_DIR, else
// $XDG_CACHE_HOME/motiontf, else ~/.cache/motiontf), never beside the user's
// data, and holds no identity: entries are named by hashes of the Series
// Instance UID, of the pixels with the grid and the trigger times, and of the
// parameters, and contain only the field. An edited or re-exported series
// that kept its UID is another entry, never stale motion.
// Bounded: after each store the least recently used entries (by their last
// load or store) are removed until the entries take at most the limit
// ($MOTIONTF_CACHE_LIMIT_MB, else 16 GiB); the entry just stored is kept.
#include "LucasKanade3D.h"
#include "MotionEstimation.h"

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

namespace motiontf::flow {

std::filesystem::path motionCacheRoot();
std::uint64_t motionCacheLimitBytes();

class MotionCache {
public:
  explicit MotionCache(std::filesystem::path root = motionCacheRoot(), std::uint64_t limitBytes = motionCacheLimitBytes());
  // The entry folder for a study and parameters.
  std::filesystem::path entry(const Cine4D& cine, const FlowParams& params) const;
  // A cached result whose geometry and parameters match, or nothing: missing,
  // different, or damaged (each file is checked against the checksum its
  // entry records) is never an error, and the caller recomputes.
  std::optional<MotionResult> load(const Cine4D& cine, const FlowParams& params) const;
  // Written under a temporary name and renamed, so a reader never sees half an entry.
  void store(const Cine4D& cine, const FlowParams& params, const MotionResult& result) const;
  // The same, but the files (hundreds of megabytes) are written by the
  // cache's own thread: this returns at once, and the result is used
  // meanwhile. What depends on `cine` is read before it returns, so the
  // study may go. Writes run one at a time, in the order asked; a process
  // waits for those pending as it exits.
  void storeInBackground(const Cine4D& cine, const FlowParams& params, std::shared_ptr<const MotionResult> result) const;
  // Returns once every write asked of storeInBackground so far has finished.
  static void waitForPendingWrites();

private:
  std::filesystem::path root_;
  std::uint64_t limitBytes_;
};

// A 64-bit hash (hex) of what the motion is computed from: the voxels, the
// grid and the trigger times.
std::string contentKey(const Cine4D& cine);

// estimateMotion through the cache: reused when present, computed and stored otherwise.
MotionResult cachedMotion(const Cine4D& cine, const FlowParams& params, Progress& progress = Progress::none(),
                          bool* fromCache = nullptr, const MotionCache& cache = MotionCache());
// The same for work whose result is wanted at once: shared, and a computed
// result is stored by the cache's own thread (MotionCache::storeInBackground).
std::shared_ptr<const MotionResult> cachedMotionStoredInBackground(const Cine4D& cine, const FlowParams& params, Progress& progress, bool* fromCache,
                                                                  const MotionCache& cache);

} // namespace motiontf::flow
