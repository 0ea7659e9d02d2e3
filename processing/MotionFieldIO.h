#pragma once
// One phase of a MotionField4D as a 3-component float MetaImage (.mha,
// compressed) with the study's geometry: readable by ITK and 3D Slicer.
#include "MotionField4D.h"

#include <cstddef>
#include <filesystem>

namespace motiontf {

void writeDisplacementMha(const MotionField4D& field, std::size_t phase, const std::filesystem::path& path);

// A screen-space motion buffer (two floats a pixel, rows as given) as a
// 2-component float MetaImage of unit spacing, through ITK.
void writeScreenMotionMha(const float* xy, std::size_t width, std::size_t height, const std::filesystem::path& path);

} // namespace motiontf
