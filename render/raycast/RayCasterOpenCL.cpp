// Host side of resources/kernels/raycast.cl: the design's expressions are
// compiled into the kernel source (cached per design by the context), only
// the attribute volumes the design names are uploaded, and the block table
// comes from the same host code the reference uses.
#include "RayCasterOpenCL.h"

#include "EmbeddedResources.h"
#include "OpenCLContext.h"
#include "RaySetup.h"
#include "ThreadPriority.h"

#include <chrono>
#include <cstring>
#include <future>
#include <numeric>
#include <stdexcept>

namespace motiontf::render {

using ocl::Buffer;
using ocl::Context;
using ocl::Kernel;

namespace {

constexpr std::size_t kIntParams = 27;  // Q's length (raycast.cl)
// The kernel finds a sample's block by shifting its voxel index.
static_assert([] {
  for (int b : detail::kBlock)
    if (b <= 0 || (b & (b - 1)) != 0) return false;
  return true;
}(), "empty-space block sizes must be powers of two");
static_assert(detail::kTileSide == 8, "raycast.cl reads tileRange by 8 x 8 pixel tiles");

std::string withDesign(const std::string& gen) {
  auto tmpl = resources::find("kernels/raycast.cl");
  if (!tmpl) throw std::runtime_error("no embedded kernels/raycast.cl");
  std::string src = *tmpl;
  const auto at = src.find("@DESIGN@");
  if (at == std::string::npos) throw std::runtime_error("kernels/raycast.cl has no @DESIGN@ marker");
  src.replace(at, 8, gen);
  return src;
}

// The kernel of every design: the attributes it reads and its expressions'
// programs come in Q and the program buffers.
const std::string& interpreterSource() {
  static const std::string source = withDesign(
      "#define USES_I ((Q[20] & 1) != 0)\n#define USES_GI ((Q[20] & 2) != 0)\n#define USES_MU ((Q[20] & 4) != 0)\n#define USES_GMU ((Q[20] & 8) != 0)\n"
      "#define USES_EV ((Q[20] & 16) != 0)\n"
      "#define tf_opacity(a_I, a_gI, a_mu, a_gmu, a_ev) run_scalar(opacityProgram, Q[21], (a_I), (a_gI), (a_mu), (a_gmu), (a_ev), colours)\n"
      "#define tf_colour(a_I, a_gI, a_mu, a_gmu, a_ev, colours) program_colour(colourProgram, Q[22], Q[23], (a_I), (a_gI), (a_mu), (a_gmu), (a_ev), (colours))\n");
  return source;
}

// A design's own kernel, by its expressions (the context caches it by this and its source).
std::string kernelName(const tf::TfDesign& d) { return "raycast:" + d.opacity.text() + "|" + d.colour.text(); }

// raycast.cl's interpreter reads these numbers.
using Op = tf::Expression::ProgramOp;
static_assert(int(Op::I) == 1 && int(Op::gmu) == 4 && int(Op::ev) == 5 && int(Op::Neg) == 6 && int(Op::Add) == 7 && int(Op::Clamp) == 13 && int(Op::Pow) == 14 &&
                  int(Op::Lut) == 15,
              "the opcodes of raycast.cl's interpreter");

std::vector<float> programOf(const tf::Expression& e) {
  std::vector<float> p;
  for (const auto& i : e.toProgram()) p.push_back(float(int(i.op))), p.push_back(i.value);
  return p;
}

// Runs the ray-casting kernel once over no pixels, so that the runtime
// compiles it for our work-group size now (PoCL does so at the first run).
void warmUp(Context& ctx, cl_program program) {
  std::vector<int> q(kIntParams, 0);
  Buffer Q(ctx, q.size() * 4, CL_MEM_READ_ONLY, q.data()), dummy(ctx, 64);
  Kernel k(program, "raycast");
  for (cl_uint a = 0; a < 21; ++a) k.arg(a, a == 12 ? Q : dummy);
  k.run(ctx, 1);
  ocl::check(clFinish(ctx.queue()), "clFinish");
}

} // namespace

std::string raycastKernelSource(const tf::TfDesign& d) {
  const unsigned u = d.attributes();
  std::string gen;
  gen += "#define USES_I " + std::to_string((u & tf::UsesI) ? 1 : 0) + "\n";
  gen += "#define USES_GI " + std::to_string((u & tf::UsesGI) ? 1 : 0) + "\n";
  gen += "#define USES_MU " + std::to_string((u & tf::UsesMu) ? 1 : 0) + "\n";
  gen += "#define USES_GMU " + std::to_string((u & tf::UsesGMu) ? 1 : 0) + "\n";
  gen += "#define USES_EV " + std::to_string((u & tf::UsesEv) ? 1 : 0) + "\n";
  gen += "// opacity: " + d.opacity.text() + "\n";
  gen += "inline float tf_opacity(float a_I, float a_gI, float a_mu, float a_gmu, float a_ev) { return " + d.opacity.toOpenCL("LUT") + "; }\n";
  gen += "// colour: " + d.colour.text() + "\n";
  gen += "inline float3 tf_colour(float a_I, float a_gI, float a_mu, float a_gmu, float a_ev, __global const float4* colours) {\n";
  gen += "#define LUT(x) cmap_table(colours, (x))\n";
  if (d.colour.isColour()) gen += "  return clamp(" + d.colour.toOpenCL("LUT") + ", 0.0f, 1.0f);\n";
  else gen += "  return LUT(clamp(" + d.colour.toOpenCL("LUT") + ", 0.0f, 1.0f));\n";
  gen += "#undef LUT\n}\n";
  return withDesign(gen);
}

struct OpenCLRayCaster::State {
  Context* ctx = nullptr;
  tf::TfDesign design;
  RenderSettings settings;
  VolumeGrid grid;
  detail::RaySetup setup;
  cl_program program = nullptr;
  bool interpretWhileBuilding = false;
  int tilesPerGroupSide = 0;  // 0: by the device
  bool interpreted = false;  // `program` is the interpreter; the design's own kernel is being built
  // A program built in the background (one at a time): the interpreter, or a design's own kernel.
  std::string buildingName;
  std::future<cl_program> building;
  std::chrono::steady_clock::time_point designSince;  // when the interpreted design was set
  std::size_t opacityProgramLength = 0, colourProgramLength = 0;  // the design's programs (0: too long to interpret)
  Buffer attr[kAttributeCount], pre, disp, blockMoves, labels, emptyRadius, curve, colours, correction, opacityProgram, colourProgram, dummy;
  detail::BlockRanges ranges;
  unsigned uses = 0;
  bool hasMotion = false, hasLabels = false, volumesReady = false, ready = false;
  std::uint8_t heartLabel = 1;
};

OpenCLRayCaster::OpenCLRayCaster() : st_(std::make_unique<State>()) {
  st_->ctx = Context::shared();
  if (!st_->ctx) throw std::runtime_error("OpenCL is not available: " + Context::unavailableReason());
  st_->dummy = Buffer(*st_->ctx, 16);
}

OpenCLRayCaster::~OpenCLRayCaster() {
  if (st_->building.valid()) st_->building.wait();
}

void OpenCLRayCaster::programArgs(std::vector<int>& q) const {
  const State& S = *st_;
  q[20] = int(S.design.attributes() | (S.settings.shading ? unsigned(tf::UsesI) : 0u));
  q[21] = int(S.opacityProgramLength);
  q[22] = int(S.colourProgramLength);
  q[23] = S.design.colour.isColour() ? 1 : 0;
}

void OpenCLRayCaster::setInputs(const tf::TfDesign& design, const RenderInputs& in, const RenderSettings& s) {
  Camera probe;
  probe.width = probe.height = 1;
  checkInputs(design, in, probe, s);
  setVolumes(in, design.attributes() | (s.shading ? unsigned(tf::UsesI) : 0u));
  setDesign(design, s);
}

void OpenCLRayCaster::setVolumes(const RenderInputs& in, unsigned uses) {
  State& S = *st_;
  Context& ctx = *S.ctx;
  S.volumesReady = S.ready = false;
  detail::checkVolumes(in, uses);
  RenderInputs used = in;  // only what was asked for is uploaded and ranged
  for (std::size_t a = 0; a < kAttributeCount; ++a)
    if (!(uses & (1u << a))) used.attributes[a] = {};
  if (in.grid.count() > (std::size_t(1) << 28)) throw std::invalid_argument("the volume is too large for the ray caster (over 2^28 voxels)");
  S.grid = in.grid;
  S.uses = uses;
  const std::size_t n = in.grid.count();
  for (std::size_t a = 0; a < kAttributeCount; ++a)
    S.attr[a] = (uses & (1u << a)) ? Buffer(ctx, n * 4, CL_MEM_READ_ONLY, in.attributes[a].data()) : Buffer();
  S.hasMotion = !in.displacementMm.empty();
  S.disp = S.hasMotion ? Buffer(ctx, n * 12, CL_MEM_READ_ONLY, in.displacementMm.data()) : Buffer();
  if (S.hasMotion) {
    const auto moves = detail::blockMotion(in, detail::blockCounts(in.grid));
    S.blockMoves = Buffer(ctx, moves.size(), CL_MEM_READ_ONLY, moves.data());
  } else {
    S.blockMoves = Buffer();
  }
  S.hasLabels = !in.labels.empty();
  S.labels = S.hasLabels ? Buffer(ctx, n, CL_MEM_READ_ONLY, in.labels.data()) : Buffer();
  S.heartLabel = in.heartLabel;
  S.ranges = detail::blockRanges(used, uses, detail::blockCounts(in.grid));
  S.volumesReady = true;
}

void OpenCLRayCaster::setDesign(const tf::TfDesign& design, const RenderSettings& s) {
  State& S = *st_;
  Context& ctx = *S.ctx;
  if (!S.volumesReady) throw std::logic_error("OpenCLRayCaster::setDesign before setVolumes");
  s.validate();
  detail::checkDesign(design, s, S.uses);
  S.ready = false;
  S.design = design;
  S.settings = s;
  detail::setupGrid(S.setup, S.grid, s);
  detail::classifyBlocks(S.setup, design, S.ranges, s);
  const auto op = programOf(design.opacity), cp = programOf(design.colour);
  S.opacityProgramLength = op.size() / 2, S.colourProgramLength = cp.size() / 2;
  chooseProgram(design);
  S.opacityProgram = Buffer(ctx, std::max<std::size_t>(op.size(), 2) * 4, CL_MEM_READ_ONLY, op.empty() ? nullptr : op.data());
  S.colourProgram = Buffer(ctx, std::max<std::size_t>(cp.size(), 2) * 4, CL_MEM_READ_ONLY, cp.empty() ? nullptr : cp.data());
  S.emptyRadius = Buffer(ctx, S.setup.emptyRadius.size(), CL_MEM_READ_ONLY, S.setup.emptyRadius.data());
  std::vector<float> cv;
  for (const auto& p : design.curve.points()) cv.push_back(float(p.first)), cv.push_back(float(p.second));
  S.curve = Buffer(ctx, cv.size() * 4, CL_MEM_READ_ONLY, cv.data());
  const auto colours = detail::colourTable(design.colourMap);
  const auto correction = detail::opacityCorrectionTable(S.setup.stepMm / s.opacityUnitMm);
  S.colours = Buffer(ctx, colours.size() * 4, CL_MEM_READ_ONLY, colours.data());
  S.correction = Buffer(ctx, correction.size() * 4, CL_MEM_READ_ONLY, correction.data());
  auto orDummy = [&](const Buffer& b) -> const Buffer& { return b.get() ? b : S.dummy; };
  const std::size_t n = S.grid.count();
  if (s.classification == Classification::Pre) {
    std::vector<int> q(kIntParams, 0);
    q[0] = int(S.grid.size[0]), q[1] = int(S.grid.size[1]), q[2] = int(S.grid.size[2]);
    q[14] = int(design.curve.points().size()), q[15] = int(design.colourMap.points().size());
    programArgs(q);
    Buffer Q(ctx, q.size() * 4, CL_MEM_READ_ONLY, q.data());
    S.pre = Buffer(ctx, n * 16);
    Kernel k(S.program, "classify");
    k.arg(0, orDummy(S.attr[0])).arg(1, orDummy(S.attr[1])).arg(2, orDummy(S.attr[2])).arg(3, orDummy(S.attr[3]));
    k.arg(4, S.curve).arg(5, S.colours).arg(6, Q).arg(7, S.pre).arg(8, S.opacityProgram).arg(9, S.colourProgram).arg(10, orDummy(S.attr[4]));
    k.run(ctx, n);
    ocl::check(clFinish(ctx.queue()), "clFinish");
  } else {
    S.pre = Buffer();
  }
  S.ready = true;
}

namespace {
const char* const kInterpreter = "raycast-interpreter";
constexpr std::chrono::milliseconds kBuildAfterRest{400};
}

void OpenCLRayCaster::startBuild(const std::string& name, const std::string& source) {
  State& S = *st_;
  Context& ctx = *S.ctx;
  S.buildingName = name;
  S.building = std::async(std::launch::async, [&ctx, name, source] {
    // Below the frames' priority: the compiler runs in this thread.
    lowerThisThreadPriority(15);
    cl_program p = ctx.programFromSource(name, source);
    warmUp(ctx, p);
    return p;
  });
}

void OpenCLRayCaster::chooseProgram(const tf::TfDesign& design) {
  State& S = *st_;
  Context& ctx = *S.ctx;
  const std::string name = kernelName(design), source = raycastKernelSource(design);
  S.interpreted = false;
  if (cl_program built = ctx.builtProgram(name, source)) {
    S.program = built;
    return;
  }
  if (!S.interpretWhileBuilding || S.opacityProgramLength == 0 || S.colourProgramLength == 0) {
    S.program = ctx.programFromSource(name, source);  // built now (or too long to interpret)
    return;
  }
  // The interpreter until the design's own kernel is built in the background.
  const std::string& interpreter = interpreterSource();
  if (!ctx.builtProgram(kInterpreter, interpreter) && S.building.valid() && S.buildingName == kInterpreter) S.building.wait();
  S.program = ctx.programFromSource(kInterpreter, interpreter);
  S.interpreted = true;
  S.designSince = std::chrono::steady_clock::now();  // its kernel is built once the design has rested (adoptBuiltProgram)
}

void OpenCLRayCaster::adoptBuiltProgram() {
  State& S = *st_;
  if (!S.building.valid()) {
    // A design typed or dragged through passes by: only one that rests gets its kernel built.
    if (S.interpreted && std::chrono::steady_clock::now() - S.designSince >= kBuildAfterRest)
      startBuild(kernelName(S.design), raycastKernelSource(S.design));
    return;
  }
  if (S.building.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
  cl_program built = nullptr;
  try {
    built = S.building.get();
  } catch (const std::exception&) {
    built = nullptr;  // the interpreter stays; the same build in the foreground would fail the same way
  }
  if (!S.interpreted) return;
  if (built && S.buildingName == kernelName(S.design)) {
    S.program = built;
    S.interpreted = false;
  }
  // Otherwise the design moved on meanwhile (or this was the interpreter):
  // its own kernel once it rests.
}

bool OpenCLRayCaster::interpreting() const { return st_->interpreted; }

void OpenCLRayCaster::setTilesPerGroupSide(int side) {
  if (side < 0 || side > 16) throw std::invalid_argument("tiles per work-group side must be 0 to 16, got " + std::to_string(side));
  st_->tilesPerGroupSide = side;
}

void OpenCLRayCaster::setInterpretWhileBuilding(bool on) {
  State& S = *st_;
  S.interpretWhileBuilding = on;
  // The interpreter itself, built before the first design needs it.
  if (on && !S.building.valid() && !S.ctx->builtProgram(kInterpreter, interpreterSource())) startBuild(kInterpreter, interpreterSource());
}

FrameBuffers OpenCLRayCaster::render(const Camera& cam) {
  State& S = *st_;
  if (!S.ready) throw std::logic_error("OpenCLRayCaster::render before setInputs");
  if (cam.width < 1 || cam.height < 1 || cam.width > 16384 || cam.height > 16384)
    throw std::invalid_argument("the output must be 1 to 16384 pixels per side, got " + std::to_string(cam.width) + " x " + std::to_string(cam.height));
  Context& ctx = *S.ctx;
  detail::setupCamera(S.setup, cam);
  const auto& R = S.setup;
  const auto& g = S.grid;
  std::vector<float> p(71, 0.0f);
  for (int i = 0; i < 16; ++i) p[size_t(i)] = float(R.invPV[size_t(i)]), p[size_t(16 + i)] = float(R.PV[size_t(i)]);
  for (int i = 0; i < 12; ++i) p[size_t(32 + i)] = float(R.worldToIndex[size_t(i)]);
  for (int d = 0; d < 3; ++d) p[size_t(44 + d)] = float(R.boxLo[size_t(d)]), p[size_t(47 + d)] = float(R.boxHi[size_t(d)]);
  p[50] = float(R.stepMm);
  p[51] = float(R.stepMm / S.settings.opacityUnitMm);
  p[52] = float(S.settings.earlyTermination);
  for (int d = 0; d < 3; ++d) p[size_t(53 + d)] = float(g.spacingMm[size_t(d)]);
  for (int i = 0; i < 9; ++i) p[size_t(56 + i)] = float(g.direction[size_t(i)]);
  for (int d = 0; d < 3; ++d) p[size_t(65 + d)] = float(R.occupiedLo[size_t(d)]), p[size_t(68 + d)] = float(R.occupiedHi[size_t(d)]);
  adoptBuiltProgram();
  std::vector<int> q(kIntParams, 0);
  q[0] = int(g.size[0]), q[1] = int(g.size[1]), q[2] = int(g.size[2]), q[3] = cam.width, q[4] = cam.height;
  q[5] = R.blocks[0], q[6] = R.blocks[1], q[7] = R.blocks[2];
  q[8] = S.settings.classification == Classification::Pre ? 1 : 0;
  q[9] = S.settings.shading ? 1 : 0;
  q[10] = S.settings.emptySpaceSkipping ? 1 : 0;
  q[11] = S.hasMotion ? 1 : 0;
  q[12] = S.hasLabels ? 1 : 0;
  q[13] = S.heartLabel;
  q[14] = int(S.design.curve.points().size()), q[15] = int(S.design.colourMap.points().size());
  q[16] = detail::kBlock[0], q[17] = detail::kBlock[1], q[18] = detail::kBlock[2];
  q[19] = R.anyOccupied ? 1 : 0;
  // The work-groups' blocks (raycast.cl): 2 x 2 tiles on a CPU, where a
  // work-group runs its items one after another and each group costs its
  // runtime a dispatch; one tile on a GPU, where they run side by side.
  // Their rows are visited with a stride near the golden section of their
  // count, coprime with it.
  const int side = S.tilesPerGroupSide > 0 ? S.tilesPerGroupSide : S.ctx->info().type == "CPU" ? 2 : 1;
  const int blockRows = (cam.height + 8 * side - 1) / (8 * side);
  int stride = std::max(1, int(blockRows * 0.618));
  while (std::gcd(stride, blockRows) != 1) ++stride;
  q[24] = stride, q[25] = side;
  q[26] = (cam.width + detail::kTileSide - 1) / detail::kTileSide;
  programArgs(q);
  const std::vector<float> tiles = S.settings.emptySpaceSkipping ? detail::tileRanges(R, cam.width, cam.height) : std::vector<float>(2, 0.0f);
  Buffer tileRange(ctx, tiles.size() * 4, CL_MEM_READ_ONLY, tiles.data());
  Buffer P(ctx, p.size() * 4, CL_MEM_READ_ONLY, p.data()), Q(ctx, q.size() * 4, CL_MEM_READ_ONLY, q.data());
  const std::size_t npix = std::size_t(cam.width) * std::size_t(cam.height);
  Buffer colour(ctx, npix * 16), motion(ctx, npix * 8), lab(ctx, S.hasLabels ? npix * 4 : 4);
  auto orDummy = [&](const Buffer& b) -> const Buffer& { return b.get() ? b : S.dummy; };
  Kernel k(S.program, "raycast");
  k.arg(0, orDummy(S.attr[0])).arg(1, orDummy(S.attr[1])).arg(2, orDummy(S.attr[2])).arg(3, orDummy(S.attr[3]));
  k.arg(4, orDummy(S.pre)).arg(5, orDummy(S.disp)).arg(6, orDummy(S.labels)).arg(7, S.emptyRadius).arg(8, S.curve).arg(9, S.correction);
  k.arg(10, S.colours).arg(11, P).arg(12, Q).arg(13, colour).arg(14, motion).arg(15, lab).arg(16, S.opacityProgram).arg(17, S.colourProgram);
  k.arg(18, orDummy(S.blockMoves)).arg(19, tileRange).arg(20, orDummy(S.attr[4]));
  k.run(ctx, std::size_t((cam.width + 8 * side - 1) / (8 * side)) * std::size_t(blockRows) * 64);
  FrameBuffers fb;
  fb.width = cam.width, fb.height = cam.height;
  fb.colour.resize(npix * 4);
  fb.motion.resize(npix * 2);
  colour.read(ctx, fb.colour.data(), npix * 16);
  motion.read(ctx, fb.motion.data(), npix * 8);
  fb.opacity.resize(npix);
  for (std::size_t i = 0; i < npix; ++i) fb.opacity[i] = fb.colour[4 * i + 3];
  if (S.hasLabels) {
    fb.labelOpacity.resize(npix);
    lab.read(ctx, fb.labelOpacity.data(), npix * 4);
  }
  return fb;
}

FrameBuffers raycastOpenCL(const tf::TfDesign& design, const RenderInputs& in, const Camera& cam, const RenderSettings& s) {
  checkInputs(design, in, cam, s);
  OpenCLRayCaster rc;
  rc.setInputs(design, in, s);
  return rc.render(cam);
}

} // namespace motiontf::render
