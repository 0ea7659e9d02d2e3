#pragma once
// Shared by both compose implementations (internal).
#include <cstdint>
#include <vector>

namespace motiontf::render::detail {

constexpr std::int64_t kFixedScale = 256;   // reverse sums in 1/256 px
constexpr double kMaxVectorPx = 65536;      // longer (or non-finite) vectors are dropped
constexpr double kMaxKdeRadius = 32;        // px

std::int64_t toFixed(float v);
std::int64_t floorDiv(std::int64_t a, std::int64_t b);
bool landable(float vx, float vy);
// The KDE window: the given radius, or the largest landing vector (at least 1 px).
double kdeRadius(const std::vector<float>& motion, int width, int height, double radiusPx);
// The device can run compose.cl (64-bit integer atomics).
bool openCLComposeAvailable();

} // namespace motiontf::render::detail
