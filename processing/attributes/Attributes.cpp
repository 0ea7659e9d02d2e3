#include "Attributes.h"

#include "MotionEstimation.h"
#include "Parallel.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <stdexcept>

namespace motiontf {

const char* attributeName(Attribute a) {
  switch (a) {
    case Attribute::I: return "I";
    case Attribute::gI: return "gI";
    case Attribute::mu: return "mu";
    case Attribute::gmu: return "gmu";
    case Attribute::ev: return "ev";
  }
  return "?";
}

std::vector<double> phaseStepScale(const Cine4D& cine) {
  const std::size_t nt = cine.geometry().size[3];
  std::vector<double> scale(nt, 1.0);
  const auto& T = cine.triggerTimesMs;
  if (!cine.triggerTimesFromHeader || T.size() != nt || nt < 2 || !(cine.rrIntervalMs > 0)) return scale;
  std::vector<double> step(nt);
  for (std::size_t t = 0; t + 1 < nt; ++t) step[t] = T[t + 1] - T[t];
  step[nt - 1] = cine.rrIntervalMs - T[nt - 1] + T[0];
  for (double s : step)
    if (!(s > 0) || !std::isfinite(s)) return scale;
  std::vector<double> sorted = step;
  std::nth_element(sorted.begin(), sorted.begin() + long(nt / 2), sorted.end());
  // A step far shorter than the typical one is a timing error, not a fast phase.
  for (double st : step)
    if (st < 0.25 * sorted[nt / 2]) return scale;
  for (std::size_t t = 0; t < nt; ++t) scale[t] = sorted[nt / 2] / step[t];
  return scale;
}

std::size_t Attributes::defaultCacheBytes() {
  if (const char* mb = std::getenv("MOTIONTF_ATTRIBUTE_CACHE_MB"); mb && *mb) {
    const double v = std::atof(mb);
    if (v > 0 && v < 1e9) return std::size_t(v * 1024 * 1024);
  }
  return std::size_t(128) << 20;
}

Attributes::Attributes(const Cine4D& cine, std::function<const MotionField4D&()> motion, std::size_t cacheBytes)
    : cine_(cine), motionProvider_(std::move(motion)), stepScale_(phaseStepScale(cine)), cacheBudget_(cacheBytes) {
}

void Attributes::intensityWindow() const {
  // On first use, not in the constructor: a viewer builds its study's
  // attributes on the GUI thread, and the percentiles read every voxel.
  std::call_once(windowOnce_, [this] {
    const auto s = flow::robustScale(cine_);
    low_ = s.low;
    high_ = s.high;
  });
}

const MotionField4D& Attributes::motion() {
  std::lock_guard lock(mutex_);
  if (!motionField_) {
    if (!motionProvider_) throw std::logic_error("mu, gmu or ev asked for, but no motion source was given");
    if (!misfit_.empty()) throw std::invalid_argument(misfit_);  // the provider is not asked twice for a field that cannot fit
    const MotionField4D& m = motionProvider_();
    const auto& g = cine_.geometry();
    const std::size_t n = g.voxelsPerPhase(), nt = g.size[3];
    auto dims = [](const CineGeometry& c) {
      return std::to_string(c.size[0]) + " x " + std::to_string(c.size[1]) + " x " + std::to_string(c.size[2]) + " voxels x " + std::to_string(c.size[3]) + " phases";
    };
    if (m.geometry.size != g.size || m.data.size() != 3 * n * nt)
      misfit_ = "the motion field does not fit the study: " + dims(m.geometry) + " (with " + std::to_string(m.data.size()) +
                " displacement values), where the study has " + dims(g) + " (" + std::to_string(3 * n * nt) + " values).";
    else if (!(m.evidence.empty() || m.evidence.size() == n * nt))
      misfit_ = "the motion field's evidence does not fit the study: " + std::to_string(m.evidence.size()) + " values, where the study's " + dims(g) +
                " need " + std::to_string(n * nt) + ".";
    if (!misfit_.empty()) throw std::invalid_argument(misfit_);
    motionField_ = &m;
  }
  return *motionField_;
}

namespace {

// The speed of the pair arriving at phase t (t - 1 -> t), at the voxels of
// phase t where its tissue arrived: each voxel y of phase t - 1 carries its
// speed |u(y)| to y + u(y), shared among the 8 voxels round that point by
// trilinear weights (what lands off the grid, and a displacement that is
// not finite or lands absurdly far, is dropped). A voxel of phase t
// takes the mean of what arrived, weighted, over at least half a voxel's
// worth: where less arrived, the rest counts as nothing moving, so that a
// voxel the tissue has just left and nothing moved into takes no speed from
// the tissue that left it. Tissue that spreads (up to twice its volume per
// step) keeps its speed.
std::vector<float> arrivingSpeed(const MotionField4D& m, const CineGeometry& g, std::size_t prev) {
  const long nx = long(g.size[0]), ny = long(g.size[1]), nz = long(g.size[2]);
  const std::size_t count = g.voxelsPerPhase();
  std::vector<float> sum(count, 0.0f), weight(count, 0.0f);
  // Patient mm to voxels along the image axes: row a is image axis a (the
  // direction's column a) over its spacing.
  double toVoxels[3][3];
  for (int a = 0; a < 3; ++a)
    for (int k = 0; k < 3; ++k) toVoxels[a][k] = g.direction[std::size_t(k * 3 + a)] / g.spacingMm[std::size_t(a)];
  const float* u = m.phase(prev);
  std::size_t i = 0;
  for (long z = 0; z < nz; ++z)
    for (long y = 0; y < ny; ++y)
      for (long x = 0; x < nx; ++x, ++i) {
        const float* v = u + 3 * i;
        if (v[0] == 0 && v[1] == 0 && v[2] == 0) {  // still: all of it stays (no speed to carry)
          weight[i] += 1;
          continue;
        }
        const float speed = float(speedOf(v));
        double p[3];
        for (int a = 0; a < 3; ++a) p[a] = double(a == 0 ? x : a == 1 ? y : z) + toVoxels[a][0] * v[0] + toVoxels[a][1] * v[1] + toVoxels[a][2] * v[2];
        if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]) || std::fabs(p[0]) > 1e9 || std::fabs(p[1]) > 1e9 || std::fabs(p[2]) > 1e9) continue;
        long lo[3];
        float f[3];
        for (int a = 0; a < 3; ++a) {
          const double fl = std::floor(p[a]);
          lo[a] = long(fl), f[a] = float(p[a] - fl);
        }
        const bool inside = lo[0] >= 0 && lo[1] >= 0 && lo[2] >= 0 && lo[0] + 1 < nx && lo[1] + 1 < ny && lo[2] + 1 < nz;
        for (int k = 0; k < 8; ++k) {
          const long c[3] = {lo[0] + (k & 1), lo[1] + ((k >> 1) & 1), lo[2] + ((k >> 2) & 1)};
          const float w = (k & 1 ? f[0] : 1 - f[0]) * (k & 2 ? f[1] : 1 - f[1]) * (k & 4 ? f[2] : 1 - f[2]);
          if (w == 0) continue;
          if (!inside && (c[0] < 0 || c[1] < 0 || c[2] < 0 || c[0] >= nx || c[1] >= ny || c[2] >= nz)) continue;
          const std::size_t j = std::size_t((c[2] * ny + c[1]) * nx + c[0]);
          sum[j] += w * speed, weight[j] += w;
        }
      }
  for (std::size_t j = 0; j < count; ++j) sum[j] /= std::max(weight[j], 0.5f);
  return sum;
}

// mu at the voxels of phase t. The flow gives each phase pair's
// displacement: the tissue's speed over that step. At phase t itself, mu
// is the speed on both sides of t: the speeds of the pair arriving at t
// (at the voxels its tissue arrived at, above) and of the pair leaving t,
// each per unit of its own phase step, in the mean that estimates a rate
// at t from two steps of unequal length (each side weighted by the other
// side's duration, so that the nearer sample counts more: equal steps
// weigh one half each, and the long step across the gating gap little).
// Thus mu belongs to the phase, as its evidence does (from both pairs),
// not to the step after it alone; it is a speed smoothed over the two
// steps round the phase. The magnitudes are combined, not the vectors:
// tissue that turns at t (as the wall does at end-systole) moves on both
// sides of t. Times the voxel's evidence, where the field has one.
struct MuOfPhase {
  const float *ahead, *evidence;
  std::vector<float> behind;
  double aheadScale, behindScale, aheadWeight, behindWeight;
  // `grid`: the study's, on which the field is defined (its voxels, spacing and axes).
  MuOfPhase(const MotionField4D& m, const CineGeometry& grid, const std::vector<double>& stepScale, std::size_t t) {
    const std::size_t nt = stepScale.size(), prev = (t + nt - 1) % nt;
    ahead = m.phase(t), evidence = m.evidenceOf(t), behind = arrivingSpeed(m, grid, prev);
    aheadScale = stepScale[t], behindScale = stepScale[prev];
    // The steps' durations are in proportion to 1 / scale.
    aheadWeight = aheadScale / (aheadScale + behindScale), behindWeight = behindScale / (aheadScale + behindScale);
  }
  float operator()(std::size_t i) const {
    const double both = aheadWeight * speedOf(ahead + 3 * i) * aheadScale + behindWeight * double(behind[i]) * behindScale;
    return float(both * (evidence ? double(evidence[i]) : 1.0));
  }
};

} // namespace

double Attributes::studyScale(Attribute a) {
  if (a == Attribute::I || a == Attribute::ev) return 1.0;
  std::lock_guard scaleLock(scaleMutex_);
  const std::size_t k = std::size_t(a);
  if (scale_[k] > 0) return scale_[k];
  std::vector<float> sample;
  const bool motionOnly = a == Attribute::mu || a == Attribute::gmu;
  // A fixed subsample (every 7th voxel): deterministic. For mu, the
  // arriving speed of each phase is spread over the whole phase and let go,
  // and mu is read at those voxels alone, as get() would (the same
  // expression), rather than made and kept as whole volumes of every phase.
  constexpr std::size_t kStride = 7;
  auto keep = [&](float x) {
    if (std::isfinite(x) && (!motionOnly || x > 0)) sample.push_back(x);
  };
  const std::size_t nt = cine_.geometry().size[3], n = cine_.geometry().voxelsPerPhase();
  if (a == Attribute::mu) {
    // The phases side by side, each into its own list, joined in order. A
    // phase in the making holds 12 bytes per voxel; as many at once as fit
    // in the attribute cache's budget (at least one), so that a large study
    // on many cores does not multiply it without bound.
    const MotionField4D& m = motion();
    std::vector<std::vector<float>> perPhase(nt);
    const std::size_t workers = std::clamp<std::size_t>(cacheBudget_ / std::max<std::size_t>(1, 12 * n), 1, std::max<std::size_t>(1, nt));
    parallelFor(workers, [&](std::size_t w) {
      for (std::size_t t = w; t < nt; t += workers) {
        const MuOfPhase mu(m, cine_.geometry(), stepScale_, t);
        for (std::size_t i = 0; i < n; i += kStride) perPhase[t].push_back(mu(i));
      }
    });
    for (const auto& list : perPhase)
      for (float x : list) keep(x);
  } else {
    for (std::size_t t = 0; t < nt; ++t) {
      const auto volume = get(a, t);
      const auto& v = *volume;
      for (std::size_t i = 0; i < v.size(); i += kStride) keep(v[i]);
    }
  }
  double p = 0;
  if (!sample.empty()) {
    const std::size_t q = std::size_t(0.99 * double(sample.size() - 1));
    std::nth_element(sample.begin(), sample.begin() + long(q), sample.end());
    p = sample[q];
  }
  scale_[k] = p > 1e-12 && std::isfinite(p) ? p : 1.0;
  return scale_[k];
}

std::vector<float> Attributes::normalised(Attribute a, std::size_t phase) {
  const float inv = float(1.0 / studyScale(a));
  const auto volume = get(a, phase);
  const auto& v = *volume;
  std::vector<float> out(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) out[i] = std::isfinite(v[i]) ? std::clamp(v[i] * inv, 0.0f, 1.0f) : 0.0f;
  return out;
}

std::vector<float> Attributes::gradientMagnitude(const std::vector<float>& v) const {
  const auto& g = cine_.geometry();
  const std::size_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  std::vector<float> out(v.size(), 0.0f);
  auto at = [&](std::size_t x, std::size_t y, std::size_t z) { return double(v[(z * ny + y) * nx + x]); };
  for (std::size_t z = 0; z < nz; ++z)
    for (std::size_t y = 0; y < ny; ++y)
      for (std::size_t x = 0; x < nx; ++x) {
        double s = 0;
        const std::size_t p[3] = {x, y, z}, n[3] = {nx, ny, nz};
        for (int d = 0; d < 3; ++d) {
          if (n[d] == 1) continue;
          std::size_t a[3] = {x, y, z}, b[3] = {x, y, z};
          a[d] = p[d] ? p[d] - 1 : 0;
          b[d] = p[d] + 1 < n[d] ? p[d] + 1 : n[d] - 1;
          const double gd = (at(b[0], b[1], b[2]) - at(a[0], a[1], a[2])) / (double(b[d] - a[d]) * g.spacingMm[size_t(d)]);
          s += gd * gd;
        }
        out[(z * ny + y) * nx + x] = float(std::sqrt(s));
      }
  return out;
}

AttributeVolume Attributes::get(Attribute a, std::size_t phase) {
  const auto& g = cine_.geometry();
  if (phase >= g.size[3]) throw std::out_of_range("phase " + std::to_string(phase) + " of " + std::to_string(g.size[3]));
  const auto key = std::make_pair(int(a), phase);
  {
    std::lock_guard lock(mutex_);
    auto it = cache_.find(key);
    if (it != cache_.end()) {
      it->second.lastUse = ++useClock_;
      return it->second.volume;
    }
  }
  std::vector<float> v;
  const std::size_t n = g.voxelsPerPhase();
  switch (a) {
    case Attribute::I: {
      v.resize(n);
      const float* src = cine_.phase(phase);
      intensityWindow();
      const double inv = 1.0 / (high_ - low_);
      for (std::size_t i = 0; i < n; ++i) {
        const double x = std::isfinite(src[i]) ? (double(src[i]) - low_) * inv : 0.0;
        v[i] = float(std::min(1.0, std::max(0.0, x)));
      }
      break;
    }
    case Attribute::gI: v = gradientMagnitude(*get(Attribute::I, phase)); break;
    case Attribute::mu: {
      const MuOfPhase mu(motion(), g, stepScale_, phase);
      v.resize(n);
      for (std::size_t i = 0; i < n; ++i) v[i] = mu(i);
      break;
    }
    case Attribute::gmu: v = gradientMagnitude(*get(Attribute::mu, phase)); break;
    case Attribute::ev: {
      const float* e = motion().evidenceOf(phase);
      v = e ? std::vector<float>(e, e + n) : std::vector<float>(n, 1.0f);
      break;
    }
  }
  auto volume = std::make_shared<const std::vector<float>>(std::move(v));
  std::lock_guard lock(mutex_);
  // Another thread may have computed the same volume meanwhile: the first one stays.
  auto [it, inserted] = cache_.try_emplace(key, Entry{volume, 0});
  it->second.lastUse = ++useClock_;
  if (!inserted) return it->second.volume;
  cacheBytes_ += volume->size() * sizeof(float);
  while (cacheBytes_ > cacheBudget_ && cache_.size() > 1) {
    auto oldest = cache_.end();
    for (auto e = cache_.begin(); e != cache_.end(); ++e)
      if (e->first != key && (oldest == cache_.end() || e->second.lastUse < oldest->second.lastUse)) oldest = e;
    cacheBytes_ -= oldest->second.volume->size() * sizeof(float);
    cache_.erase(oldest);
  }
  return volume;
}

bool Attributes::isCached(Attribute a, std::size_t phase) const {
  std::lock_guard lock(mutex_);
  return cache_.count({int(a), phase}) > 0;
}

std::size_t Attributes::cachedCount() const {
  std::lock_guard lock(mutex_);
  return cache_.size();
}

std::size_t Attributes::cachedBytes() const {
  std::lock_guard lock(mutex_);
  return cacheBytes_;
}

} // namespace motiontf
