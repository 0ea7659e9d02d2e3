#pragma once
// Loops that the compiler runs across vector lanes (the cycle closure's
// chains, the evidence's residuals), built once per x86-64 instruction set
// (AVX-512, AVX2, the baseline) from one always-inline body, and run in the
// widest the processor has. Their files are built without fused
// multiply-adds (processing/CMakeLists.txt), so every build gives the same
// bits. Elsewhere (another processor, another compiler) only the baseline is
// built.
#include <cmath>
#include <vector>

#if (defined(__GNUC__) || defined(__clang__)) && defined(__x86_64__)  // (on i386 the baseline is x87, of other precision)
#define MOTIONTF_VECTOR_LANES 1
#endif

namespace motiontf::flow {

enum class Lanes { Avx512, Avx2, Baseline };

// The builds this processor runs, the widest first.
inline std::vector<Lanes> availableLanes() {
  std::vector<Lanes> v;
#if defined(MOTIONTF_VECTOR_LANES)
  if (__builtin_cpu_supports("avx512f")) v.push_back(Lanes::Avx512);
  if (__builtin_cpu_supports("avx2")) v.push_back(Lanes::Avx2);
#endif
  v.push_back(Lanes::Baseline);
  return v;
}

inline const char* lanesName(Lanes l) { return l == Lanes::Avx512 ? "avx512f" : l == Lanes::Avx2 ? "avx2" : "baseline"; }

// std::clamp(v, 0, last), NaN and infinity to 0, by selects only: a branch
// would keep a loop out of vector lanes.
template <typename T>
__attribute__((always_inline)) inline T clampToGrid(T v, T last) {
  const T lo = v < T(0) ? T(0) : v;
  const T c = last < lo ? last : lo;
  return std::isfinite(v) ? c : T(0);
}

// A function's three builds (those not built: null).
template <typename F>
struct LaneBuilds {
  F avx512 = nullptr, avx2 = nullptr, baseline = nullptr;
  F of(Lanes l) const { return l == Lanes::Avx512 ? avx512 : l == Lanes::Avx2 ? avx2 : baseline; }
  F widest() const { return of(availableLanes().front()); }
};

} // namespace motiontf::flow
