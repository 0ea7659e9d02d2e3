#include "MotionCache.h"

#include "AtomicFile.h"

#include <nlohmann/json.hpp>
#include <xxhash.h>

#include <algorithm>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <cstdlib>
#include <fstream>
#include <random>

namespace fs = std::filesystem;

namespace motiontf::flow {
namespace {

// The cache's layout: the field and the evidence, each with its XXH3
// checksum, under a content key in XXH3. An entry of another format is
// computed again.
constexpr int kFormat = 4;

std::string hex(std::uint64_t h) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", (unsigned long long)h);
  return b;
}
std::string hex64(const std::string& s) { return hex(XXH3_64bits(s.data(), s.size())); }

// The checksum of a stored block: a damaged or half-written file fails it.
// XXH3 (libxxhash): these blocks are hundreds of megabytes, read on every
// cached open, where a byte-at-a-time hash costs a third of a second.
std::string checksum(const std::vector<float>& values) { return hex(XXH3_64bits(values.data(), values.size() * sizeof(float))); }

nlohmann::json geometryJson(const CineGeometry& g) {
  return {{"size", g.size}, {"spacingMm", g.spacingMm}, {"originMm", g.originMm}, {"direction", g.direction}};
}

} // namespace

fs::path motionCacheRoot() {
  if (const char* d = std::getenv("MOTIONTF_CACHE_DIR"); d && *d) return fs::path(d);
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return fs::path(x) / "motiontf";
  if (const char* h = std::getenv("HOME"); h && *h) return fs::path(h) / ".cache" / "motiontf";
  return fs::temp_directory_path() / "motiontf-cache";
}

std::uint64_t motionCacheLimitBytes() {
  if (const char* v = std::getenv("MOTIONTF_CACHE_LIMIT_MB"); v && *v) {
    const double mb = std::atof(v);
    if (mb > 0 && mb < 1e12) return std::uint64_t(mb * 1024 * 1024);
  }
  return std::uint64_t(16) << 30;
}

MotionCache::MotionCache(fs::path root, std::uint64_t limitBytes) : root_(std::move(root)), limitBytes_(limitBytes) {}

std::string contentKey(const Cine4D& cine) {
  const auto& g = cine.geometry();
  const std::uint64_t voxels = XXH3_64bits(cine.voxels(), g.voxelsPerPhase() * g.size[3] * sizeof(float));
  const std::string grid = geometryJson(g).dump() + nlohmann::json(cine.triggerTimesMs).dump() + std::to_string(cine.rrIntervalMs);
  return hex(XXH3_64bits_withSeed(grid.data(), grid.size(), voxels));
}

fs::path MotionCache::entry(const Cine4D& cine, const FlowParams& p) const {
  return root_ / "motion" / (hex64(cine.seriesInstanceUid) + "-" + contentKey(cine) + "-" + hex64(p.key()));
}

std::optional<MotionResult> MotionCache::load(const Cine4D& cine, const FlowParams& p) const {
  const fs::path e = entry(cine, p);
  std::ifstream meta(e / "meta.json");
  if (!meta) return std::nullopt;
  // In use from now, before its hundreds of megabytes are read: a store by
  // another process meanwhile evicts others first.
  std::error_code used;
  fs::last_write_time(e / "meta.json", fs::file_time_type::clock::now(), used);
  try {
    nlohmann::json j = nlohmann::json::parse(meta);
    if (j.at("format") != kFormat || j.at("params") != p.key() || j.at("geometry") != geometryJson(cine.geometry())) return std::nullopt;
    MotionResult r;
    r.field = MotionField4D(cine.geometry());
    std::ifstream bin(e / "field.f32", std::ios::binary);
    bin.read(reinterpret_cast<char*>(r.field.data.data()), std::streamsize(r.field.data.size() * sizeof(float)));
    if (bin.gcount() != std::streamsize(r.field.data.size() * sizeof(float)) || bin.peek() != EOF) return std::nullopt;
    if (j.at("fieldChecksum").get<std::string>() != checksum(r.field.data)) return std::nullopt;
    for (float x : r.field.data)
      if (!std::isfinite(x)) return std::nullopt;
    if (j.at("evidence").get<bool>()) {
      r.field.evidence.assign(cine.geometry().voxelsPerPhase() * cine.geometry().size[3], 0.0f);
      std::ifstream ev(e / "evidence.f32", std::ios::binary);
      ev.read(reinterpret_cast<char*>(r.field.evidence.data()), std::streamsize(r.field.evidence.size() * sizeof(float)));
      if (ev.gcount() != std::streamsize(r.field.evidence.size() * sizeof(float)) || ev.peek() != EOF) return std::nullopt;
      if (j.at("evidenceChecksum").get<std::string>() != checksum(r.field.evidence)) return std::nullopt;
      for (float x : r.field.evidence)
        if (!(x >= 0 && x <= 1)) return std::nullopt;
    }
    r.unsolved = j.at("unsolved").get<std::vector<std::size_t>>();
    r.warnings = j.at("warnings").get<std::vector<std::string>>();
    r.backend = j.at("backend").get<std::string>();  // what computed it; cachedMotion's flag says it came from here
    r.secondsPerPair = j.at("secondsPerPair").get<double>();
    return r;
  } catch (...) {
    return std::nullopt;  // a damaged entry is recomputed, not an error
  }
}

namespace {

// Removes the least recently used entries (by their meta.json's time) until
// all take at most `limit` bytes, never `keep`. Entries being written
// (hidden temporaries) are not entries yet.
void evictBeyond(const fs::path& motion, std::uint64_t limit, const fs::path& keep) {
  struct Entry {
    fs::path dir;
    fs::file_time_type used;
    std::uint64_t bytes = 0;
  };
  std::vector<Entry> entries;
  std::uint64_t total = 0;
  std::error_code ec;
  for (auto it = fs::directory_iterator(motion, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
    if (!it->is_directory(ec) || it->path().filename().string().front() == '.') continue;
    Entry en{it->path(), fs::last_write_time(it->path() / "meta.json", ec), 0};
    if (ec) en.used = fs::file_time_type::min(), ec.clear();
    for (auto f = fs::directory_iterator(it->path(), ec); !ec && f != fs::directory_iterator(); f.increment(ec))
      if (f->is_regular_file(ec)) en.bytes += f->file_size(ec);
    ec.clear();
    total += en.bytes;
    entries.push_back(std::move(en));
  }
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.used < b.used; });
  for (const auto& en : entries) {
    if (total <= limit) break;
    if (en.dir == keep) continue;
    fs::remove_all(en.dir, ec);
    total -= en.bytes;
  }
}

// An entry's files: the field, the evidence and their metadata (`meta`
// already holds what comes from the study).
void writeEntry(const fs::path& e, nlohmann::json meta, const MotionResult& r, std::uint64_t limit) {
  std::error_code ec;
  fs::remove_all(e, ec);  // a stale or damaged entry
  auto check = [](const std::ofstream& o) {
    if (!o) throw std::runtime_error("cache write failed");
  };
  try {
    writeFolderAtomically(e, [&](const fs::path& tmp) {
      std::ofstream bin(tmp / "field.f32", std::ios::binary);
      bin.write(reinterpret_cast<const char*>(r.field.data.data()), std::streamsize(r.field.data.size() * sizeof(float)));
      check(bin);
      if (!r.field.evidence.empty()) {
        std::ofstream ev(tmp / "evidence.f32", std::ios::binary);
        ev.write(reinterpret_cast<const char*>(r.field.evidence.data()), std::streamsize(r.field.evidence.size() * sizeof(float)));
        check(ev);
      }
      meta["fieldChecksum"] = checksum(r.field.data);
      if (!r.field.evidence.empty()) meta["evidenceChecksum"] = checksum(r.field.evidence);
      std::ofstream out(tmp / "meta.json");
      out << meta.dump(1);
      check(out);
    });
    evictBeyond(e.parent_path(), limit, e);
  } catch (const std::exception&) {
    // A cache that cannot be written is only slower.
  }
}

nlohmann::json entryMeta(const Cine4D& cine, const FlowParams& p, const MotionResult& r) {
  return {{"format", kFormat}, {"params", p.key()}, {"evidence", !r.field.evidence.empty()}, {"geometry", geometryJson(cine.geometry())},
          {"unsolved", r.unsolved}, {"warnings", r.warnings}, {"backend", r.backend}, {"secondsPerPair", r.secondsPerPair}};
}

// The thread that writes entries for storeInBackground, one at a time. A
// static object: its destructor, as the process exits, lets the pending
// writes finish.
class Writer {
public:
  static Writer& get() {
    static Writer w;
    return w;
  }
  void add(std::function<void()> job) {
    std::lock_guard lock(mutex_);
    jobs_.push_back(std::move(job));
    if (!thread_.joinable()) thread_ = std::thread([this] { run(); });
    wake_.notify_all();
  }
  void waitIdle() {
    std::unique_lock lock(mutex_);
    idle_.wait(lock, [this] { return jobs_.empty() && !busy_; });
  }
  ~Writer() {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
      wake_.notify_all();
    }
    if (thread_.joinable()) thread_.join();
  }

private:
  void run() {
    std::unique_lock lock(mutex_);
    for (;;) {
      wake_.wait(lock, [this] { return stop_ || !jobs_.empty(); });
      if (jobs_.empty()) return;  // stopping, nothing left
      auto job = std::move(jobs_.front());
      jobs_.pop_front();
      busy_ = true;
      lock.unlock();
      job();
      lock.lock();
      busy_ = false;
      idle_.notify_all();
    }
  }
  std::mutex mutex_;
  std::condition_variable wake_, idle_;
  std::deque<std::function<void()>> jobs_;
  bool busy_ = false, stop_ = false;
  std::thread thread_;
};

} // namespace

void MotionCache::store(const Cine4D& cine, const FlowParams& p, const MotionResult& r) const {
  writeEntry(entry(cine, p), entryMeta(cine, p, r), r, limitBytes_);
}

void MotionCache::storeInBackground(const Cine4D& cine, const FlowParams& p, std::shared_ptr<const MotionResult> r) const {
  if (!r) return;
  Writer::get().add([e = entry(cine, p), meta = entryMeta(cine, p, *r), r, limit = limitBytes_] { writeEntry(e, meta, *r, limit); });
}

void MotionCache::waitForPendingWrites() { Writer::get().waitIdle(); }

namespace {

std::optional<MotionResult> loadReported(const Cine4D& cine, const FlowParams& params, Progress& progress, bool* fromCache, const MotionCache& cache) {
  auto r = cache.load(cine, params);
  if (fromCache) *fromCache = r.has_value();
  if (r) progress.report(1.0, "motion from cache");
  return r;
}

} // namespace

MotionResult cachedMotion(const Cine4D& cine, const FlowParams& params, Progress& progress, bool* fromCache, const MotionCache& cache) {
  if (auto r = loadReported(cine, params, progress, fromCache, cache)) return std::move(*r);
  MotionResult r = estimateMotion(cine, params, progress);
  cache.store(cine, params, r);
  return r;
}

std::shared_ptr<const MotionResult> cachedMotionStoredInBackground(const Cine4D& cine, const FlowParams& params, Progress& progress, bool* fromCache,
                                                                  const MotionCache& cache) {
  if (auto r = loadReported(cine, params, progress, fromCache, cache)) return std::make_shared<const MotionResult>(std::move(*r));
  auto r = std::make_shared<const MotionResult>(estimateMotion(cine, params, progress));
  cache.storeInBackground(cine, params, r);
  return r;
}

} // namespace motiontf::flow
