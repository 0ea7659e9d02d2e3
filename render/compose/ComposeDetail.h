#pragma once
// Shared by both compose implementations (internal).
#include "Compose.h"

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace motiontf::render::detail {

constexpr std::int64_t kFixedScale = 256;   // reverse sums in 1/256 px
constexpr double kMaxVectorPx = 65536;      // longer (or non-finite) vectors are dropped
constexpr double kMaxKdeRadius = 32;        // px

std::int64_t toFixed(float v);
std::int64_t floorDiv(std::int64_t a, std::int64_t b);
bool landable(float vx, float vy);

// Where pixel (x, y)'s vector lands, in fixed point: false when it is
// non-finite, too long, or leaves the image.
struct Landing {
  std::int64_t fx, fy;     // the vector in 1/256 px
  std::size_t pixel;       // landing pixel index
};
bool land(const std::vector<float>& motion, int width, int height, int x, int y, Landing& out);

// The KDE window: the given radius, or the largest landing vector (at least 1 px).
double kdeRadius(const std::vector<float>& motion, int width, int height, double radiusPx);

// A zeroed reverse buffer for the motion buffer's size (checked), its KDE window chosen.
ReverseBuffer emptyReverse(const std::vector<float>& motion, int width, int height, double radiusPx);

// A vector's weight in the reverse scatter: its pixel's opacity in 1/256
// steps (non-finite: 0); one opacity per pixel or none (checked).
std::int32_t opacityWeight(float alpha);
void checkOpacity(std::span<const float> opacity, std::size_t pixels);

// The device can run compose.cl (64-bit integer atomics).
bool openCLComposeAvailable();

} // namespace motiontf::render::detail
