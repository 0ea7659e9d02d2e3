#pragma once
// Shared by both ray casters (internal): the frame's matrices, the volume's
// index box, and the empty-space block table. Computed once per frame on the
// host in double, so both implementations skip exactly the same blocks.
#include "RayCaster.h"

#include <array>
#include <cstdint>
#include <vector>

namespace motiontf::render::detail {

constexpr std::array<int, 3> kBlock{8, 8, 2};   // voxels per empty-space block

struct RaySetup {
  std::array<double, 16> invPV;     // clip -> world
  std::array<double, 16> PV;        // world -> clip
  std::array<double, 12> worldToIndex;  // 3x4 row-major: index = M (p, 1)
  std::array<double, 3> boxLo, boxHi;   // index-space box sampled
  double stepMm = 1;
  std::array<int, 3> blocks{1, 1, 1};   // block counts per axis
  std::vector<std::uint8_t> occupied;   // per block: 1 if any sample there can have opacity > 0
  // Per block: 0 when occupied; otherwise 1 + r, where every block within r
  // blocks of it along each axis (the cube of side 2r + 1) is empty, so a ray
  // in it may leap to where it leaves that cube (capped at 255).
  std::vector<std::uint8_t> emptyRadius;
  bool anyOccupied = true;
  std::array<double, 3> occupiedLo, occupiedHi;  // index-space box of the occupied blocks (rays march only there)
};

// checkInputs in parts, for a caster that takes volumes and designs apart
// (each throws std::invalid_argument, one sentence): the grid; a design
// against the attributes `available` (bits I, gI, mu, gmu, ev); the attributes
// in `uses`, the displacement and the labels against the grid.
void checkGrid(const VolumeGrid& g);
void checkDesign(const tf::TfDesign& design, const RenderSettings& s, unsigned available);
void checkVolumes(const RenderInputs& in, unsigned uses);

// Both parts; or the volume part once per inputs and the camera part per frame.
RaySetup makeRaySetup(const tf::TfDesign& design, const RenderInputs& in, const Camera& cam, const RenderSettings& s);
void setupVolume(RaySetup& r, const tf::TfDesign& design, const RenderInputs& in, const RenderSettings& s);
void setupCamera(RaySetup& r, const Camera& cam);

// The volume part in two steps, so that a design edit redoes only the
// second: per block, the range of each attribute (I, gI, mu, gmu, ev; empty
// where not asked for) over the voxels its samples read, which depends on
// the volumes alone; then the blocks' occupancy under a design.
using BlockRanges = std::vector<std::array<tf::Interval, kAttributeCount>>;
std::array<int, 3> blockCounts(const VolumeGrid& g);
void setupGrid(RaySetup& r, const VolumeGrid& g, const RenderSettings& s);  // all blocks occupied
BlockRanges blockRanges(const RenderInputs& in, unsigned uses, const std::array<int, 3>& blocks);
// Per block: 1 where some voxel its samples interpolate from has a finite,
// non-zero displacement; elsewhere every sample's displacement is 0 (or
// non-finite, which the casters count as 0), so the motion buffer's gather
// may be skipped there without changing a bit of it.
std::vector<std::uint8_t> blockMotion(const RenderInputs& in, const std::array<int, 3>& blocks);
void classifyBlocks(RaySetup& r, const tf::TfDesign& design, const BlockRanges& ranges, const RenderSettings& s);

// Per tile of kTileSide x kTileSide pixels of a width x height image (row
// by row, the last tiles of a row or column partial), the interval (lo, hi)
// of the ray parameter t (0 on the near plane, 1 on the far one) outside
// which a ray through the centre of one of its pixels meets no occupied
// block; lo > hi where it meets none at all. From the blocks' boxes
// projected through the camera: conservative (a pixel's margin, and the
// whole of [0, 1] for every tile when a block in view reaches the eye's
// plane or the projection's depth varies across the image). The casters
// use it only with skipping on.
constexpr int kTileSide = 8;  // raycast.cl's kTileSide
std::vector<float> tileRanges(const RaySetup& r, int width, int height);

// emptyRadius from the occupied flags of a block grid of n blocks per axis.
std::vector<std::uint8_t> emptyRadii(const std::vector<std::uint8_t>& occupied, const std::array<int, 3>& n);

// The OpenCL caster's tables (raycast.cl), sized as the kernel's constants:
// the colour map at kColourTable + 1 even steps over [0,1] (RGBA, A unused),
// and 1 - (1 - a)^exponent at kCorrectionTable + 1 even steps of a.
constexpr int kColourTable = 1024, kCorrectionTable = 4096;
std::vector<float> colourTable(const tf::ColourMap& map);
std::vector<float> opacityCorrectionTable(double exponent);

// Row-major 4x4 helpers.
std::array<double, 16> multiply(const std::array<double, 16>& a, const std::array<double, 16>& b);
std::array<double, 16> inverse(const std::array<double, 16>& m);  // throws if singular

} // namespace motiontf::render::detail
