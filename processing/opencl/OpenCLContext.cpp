#include "OpenCLContext.h"

#include <cstring>

#include "EmbeddedResources.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <vector>

namespace motiontf::ocl {

const char* errorName(cl_int c) {
  switch (c) {
#define E(x) \
  case x: return #x;
    E(CL_SUCCESS) E(CL_DEVICE_NOT_FOUND) E(CL_DEVICE_NOT_AVAILABLE) E(CL_COMPILER_NOT_AVAILABLE) E(CL_MEM_OBJECT_ALLOCATION_FAILURE)
    E(CL_OUT_OF_RESOURCES) E(CL_OUT_OF_HOST_MEMORY) E(CL_BUILD_PROGRAM_FAILURE) E(CL_INVALID_VALUE) E(CL_INVALID_DEVICE)
    E(CL_INVALID_CONTEXT) E(CL_INVALID_COMMAND_QUEUE) E(CL_INVALID_MEM_OBJECT) E(CL_INVALID_PROGRAM) E(CL_INVALID_PROGRAM_EXECUTABLE)
    E(CL_INVALID_KERNEL_NAME) E(CL_INVALID_KERNEL) E(CL_INVALID_ARG_INDEX) E(CL_INVALID_ARG_VALUE) E(CL_INVALID_ARG_SIZE)
    E(CL_INVALID_KERNEL_ARGS) E(CL_INVALID_WORK_GROUP_SIZE) E(CL_INVALID_WORK_ITEM_SIZE) E(CL_INVALID_GLOBAL_OFFSET)
    E(CL_INVALID_BUFFER_SIZE) E(CL_INVALID_OPERATION) E(CL_INVALID_BINARY) E(CL_INVALID_BUILD_OPTIONS) case -1001: return "CL_PLATFORM_NOT_FOUND_KHR";
#undef E
    default: return "unknown OpenCL error";
  }
}

OpenCLError::OpenCLError(const std::string& call, cl_int code)
    : std::runtime_error("OpenCL call " + call + " failed: " + errorName(code) + " (" + std::to_string(code) + ")"), code_(code) {}

OpenCLError::OpenCLError(cl_int code, const std::string& message) : std::runtime_error(message), code_(code) {}

void check(cl_int code, const char* call) {
  if (code != CL_SUCCESS) throw OpenCLError(call, code);
}

namespace {

std::string deviceString(cl_device_id d, cl_device_info what) {
  size_t n = 0;
  clGetDeviceInfo(d, what, 0, nullptr, &n);
  std::string s(n, '\0');
  clGetDeviceInfo(d, what, n, s.data(), nullptr);
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return s;
}

std::mutex& sharedMutex() {
  static std::mutex m;
  return m;
}
std::string& reason() {
  static std::string r;
  return r;
}

} // namespace

Context* Context::shared() {
  static std::unique_ptr<Context> instance;
  static bool tried = false;
  std::lock_guard lock(sharedMutex());
  if (tried) return instance.get();
  tried = true;
  const char* env = std::getenv("MOTIONTF_OPENCL_DEVICE");
  const std::string want = env ? lower(env) : "";
  if (want == "none" || want == "reference") {
    reason() = "OpenCL is disabled by MOTIONTF_OPENCL_DEVICE=" + want + "; the CPU reference path is used.";
    return nullptr;
  }
  cl_uint np = 0;
  if (clGetPlatformIDs(0, nullptr, &np) != CL_SUCCESS || np == 0) {
    reason() = "no OpenCL platform is installed (install pocl-opencl-icd or a GPU driver); the CPU reference path is used.";
    return nullptr;
  }
  std::vector<cl_platform_id> platforms(np);
  clGetPlatformIDs(np, platforms.data(), nullptr);
  struct Candidate {
    cl_platform_id platform;
    cl_device_id device;
    cl_device_type type;
    std::string name;
  };
  std::vector<Candidate> all;
  for (auto p : platforms) {
    cl_uint nd = 0;
    if (clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, 0, nullptr, &nd) != CL_SUCCESS || nd == 0) continue;
    std::vector<cl_device_id> devs(nd);
    clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, nd, devs.data(), nullptr);
    for (auto d : devs) {
      cl_device_type t = 0;
      clGetDeviceInfo(d, CL_DEVICE_TYPE, sizeof t, &t, nullptr);
      cl_bool avail = CL_FALSE;
      clGetDeviceInfo(d, CL_DEVICE_AVAILABLE, sizeof avail, &avail, nullptr);
      if (avail) all.push_back({p, d, t, deviceString(d, CL_DEVICE_NAME)});
    }
  }
  if (all.empty()) {
    reason() = "OpenCL platforms exist but none has an available device; the CPU reference path is used.";
    return nullptr;
  }
  const Candidate* pick = nullptr;
  if (want.empty() || want == "gpu") {
    for (auto& c : all)
      if (c.type & CL_DEVICE_TYPE_GPU) { pick = &c; break; }
    if (!pick && want == "gpu") {
      reason() = "MOTIONTF_OPENCL_DEVICE=gpu but no OpenCL GPU is available; the CPU reference path is used.";
      return nullptr;
    }
  }
  if (!pick && (want.empty() || want == "cpu"))
    for (auto& c : all)
      if (c.type & CL_DEVICE_TYPE_CPU) { pick = &c; break; }
  if (!pick && !want.empty() && want != "cpu")
    for (auto& c : all)
      if (lower(c.name).find(want) != std::string::npos) { pick = &c; break; }
  if (!pick && want.empty()) pick = &all.front();
  if (!pick) {
    reason() = "no OpenCL device matches MOTIONTF_OPENCL_DEVICE=" + want + "; the CPU reference path is used.";
    return nullptr;
  }

  auto ctx = std::unique_ptr<Context>(new Context());
  ctx->device_ = pick->device;
  cl_int err = CL_SUCCESS;
  cl_context_properties props[] = {CL_CONTEXT_PLATFORM, cl_context_properties(pick->platform), 0};
  ctx->context_ = clCreateContext(props, 1, &pick->device, nullptr, nullptr, &err);
  if (err != CL_SUCCESS) {
    reason() = std::string("clCreateContext failed: ") + errorName(err) + "; the CPU reference path is used.";
    return nullptr;
  }
  ctx->profile_ = std::getenv("MOTIONTF_OPENCL_PROFILE") != nullptr;
  ctx->queue_ = clCreateCommandQueue(ctx->context_, pick->device, ctx->profile_ ? CL_QUEUE_PROFILING_ENABLE : 0, &err);
  if (err != CL_SUCCESS) {
    reason() = std::string("clCreateCommandQueue failed: ") + errorName(err) + "; the CPU reference path is used.";
    return nullptr;
  }
  DeviceInfo& i = ctx->info_;
  {
    size_t n = 0;
    clGetPlatformInfo(pick->platform, CL_PLATFORM_NAME, 0, nullptr, &n);
    i.platform.assign(n, '\0');
    clGetPlatformInfo(pick->platform, CL_PLATFORM_NAME, n, i.platform.data(), nullptr);
    while (!i.platform.empty() && i.platform.back() == '\0') i.platform.pop_back();
  }
  i.name = pick->name;
  i.vendor = deviceString(pick->device, CL_DEVICE_VENDOR);
  i.version = deviceString(pick->device, CL_DEVICE_VERSION);
  i.driver = deviceString(pick->device, CL_DRIVER_VERSION);
  i.type = (pick->type & CL_DEVICE_TYPE_GPU) ? "GPU" : (pick->type & CL_DEVICE_TYPE_CPU) ? "CPU" : "accelerator";
  cl_ulong mem = 0;
  clGetDeviceInfo(pick->device, CL_DEVICE_GLOBAL_MEM_SIZE, sizeof mem, &mem, nullptr);
  i.globalMemoryBytes = size_t(mem);
  cl_ulong maxAlloc = 0;
  clGetDeviceInfo(pick->device, CL_DEVICE_MAX_MEM_ALLOC_SIZE, sizeof maxAlloc, &maxAlloc, nullptr);
  i.maxAllocationBytes = size_t(maxAlloc);
  if (const char* forced = std::getenv("MOTIONTF_OPENCL_MEMORY_MB"); forced && *forced) {
    const double mb = std::atof(forced);
    if (mb > 0) {
      const double forced = mb * 1024 * 1024;  // compared as a double: no conversion of a huge value
      if (forced < double(i.globalMemoryBytes)) i.globalMemoryBytes = size_t(forced);
      i.maxAllocationBytes = std::min(i.maxAllocationBytes, i.globalMemoryBytes);
    }
  }
  if (const char* extra = std::getenv("MOTIONTF_OPENCL_BUILD_OPTIONS")) ctx->extraBuildOptions_ = extra;
  cl_uint cu = 0;
  clGetDeviceInfo(pick->device, CL_DEVICE_MAX_COMPUTE_UNITS, sizeof cu, &cu, nullptr);
  i.computeUnits = cu;
  size_t wg = 0;
  clGetDeviceInfo(pick->device, CL_DEVICE_MAX_WORK_GROUP_SIZE, sizeof wg, &wg, nullptr);
  ctx->workGroupSize_ = std::max<size_t>(1, std::min<size_t>(64, wg));
  i.doublePrecision = deviceString(pick->device, CL_DEVICE_EXTENSIONS).find("cl_khr_fp64") != std::string::npos;
  instance = std::move(ctx);
  return instance.get();
}

std::string Context::unavailableReason() {
  std::lock_guard lock(sharedMutex());
  return reason();
}

Context::~Context() {
  if (profile_)
    for (const auto& [k, ms] : kernelMs_) std::fprintf(stderr, "opencl profile: %-28s %9.1f ms\n", k.c_str(), ms);
  for (auto& [k, p] : programs_) clReleaseProgram(p);
  if (queue_) clReleaseCommandQueue(queue_);
  if (context_) clReleaseContext(context_);
}

cl_program Context::program(const std::string& resource, const std::string& options) {
  auto src = resources::find(resource);
  if (!src) throw std::runtime_error("no embedded OpenCL source named " + resource);
  return programFromSource(resource, *src, options);
}

cl_program Context::builtProgram(const std::string& name, const std::string& source, const std::string& options) {
  std::lock_guard lock(mutex_);
  const auto it = programs_.find(name + "\n" + options + "\n" + source);
  return it == programs_.end() ? nullptr : it->second;
}

cl_program Context::programFromSource(const std::string& name, const std::string& source, const std::string& options) {
  // One build at a time, outside the cache's lock, so that a build in the
  // background holds up no lookup of a built program; a thread that waited
  // for another's build of the same program finds it in the cache.
  if (cl_program p = builtProgram(name, source, options)) return p;
  std::lock_guard build(buildMutex_);
  if (cl_program p = builtProgram(name, source, options)) return p;
  cl_program p = buildProgram(name, source, options);
  std::lock_guard lock(mutex_);
  programs_[name + "\n" + options + "\n" + source] = p;
  return p;
}

cl_program Context::buildProgram(const std::string& name, const std::string& source, const std::string& options) {
  const char* text = source.c_str();
  const size_t len = source.size();
  cl_int err = CL_SUCCESS;
  cl_program p = clCreateProgramWithSource(context_, 1, &text, &len, &err);
  check(err, "clCreateProgramWithSource");
  // Strict IEEE maths: results must not change with the device's fast paths,
  // and the reference comparison stays meaningful.
  const std::string opts = "-cl-std=CL1.2 " + options + (extraBuildOptions_.empty() ? "" : " " + extraBuildOptions_);
  err = clBuildProgram(p, 1, &device_, opts.c_str(), nullptr, nullptr);
  if (err != CL_SUCCESS) {
    size_t n = 0;
    clGetProgramBuildInfo(p, device_, CL_PROGRAM_BUILD_LOG, 0, nullptr, &n);
    std::string log(n, '\0');
    clGetProgramBuildInfo(p, device_, CL_PROGRAM_BUILD_LOG, n, log.data(), nullptr);
    clReleaseProgram(p);
    // The log's first error line names the problem; the rest is context.
    std::string first;
    for (std::size_t at = 0, end; at < log.size(); at = end + 1) {
      end = log.find('\n', at);
      if (end == std::string::npos) end = log.size();
      const std::string line = log.substr(at, end - at);
      if (first.empty() && line.find_first_not_of(" \t\r\0") != std::string::npos) first = line;
      if (line.find("error") != std::string::npos) {
        first = line;
        break;
      }
    }
    while (!first.empty() && (first.back() == '\0' || first.back() == ' ' || first.back() == '.')) first.pop_back();
    throw OpenCLError(err, "the OpenCL kernel " + name + " could not be built on '" + info_.name + "' (" + errorName(err) + ": " +
                               (first.empty() ? "no build log" : first) + ").");
  }
  return p;
}

namespace {

std::string megabytes(std::size_t bytes) {
  char b[32];
  if (bytes < 1024 * 1024) std::snprintf(b, sizeof b, "%.1f KB", double(bytes) / 1024.0);
  else if (bytes < std::size_t(1) << 30) std::snprintf(b, sizeof b, "%.1f MB", double(bytes) / (1024.0 * 1024.0));
  else std::snprintf(b, sizeof b, "%.2f GB", double(bytes) / (1024.0 * 1024.0 * 1024.0));
  return b;
}

} // namespace

Buffer::Buffer(Context& ctx, size_t bytes, cl_mem_flags flags, const void* host) : bytes_(bytes), ctx_(&ctx) {
  const DeviceInfo& device = ctx.info();
  if (device.maxAllocationBytes && bytes > device.maxAllocationBytes)
    throw OpenCLError(CL_INVALID_BUFFER_SIZE, "the OpenCL device '" + device.name + "' cannot hold a buffer of " + megabytes(bytes) + " (at most " +
                                                  megabytes(device.maxAllocationBytes) + " at once).");
  // Reserve the bytes before the buffer exists, so that threads allocating at once cannot all pass.
  for (std::size_t inUse = ctx.bytesInUse_;;) {
    if (device.globalMemoryBytes && bytes > device.globalMemoryBytes - std::min(inUse, device.globalMemoryBytes))
      throw OpenCLError(CL_MEM_OBJECT_ALLOCATION_FAILURE, "the OpenCL device '" + device.name + "' is out of memory: " + megabytes(bytes) +
                                                              " more with " + megabytes(inUse) + " in use, of " +
                                                              megabytes(device.globalMemoryBytes) + ".");
    if (ctx.bytesInUse_.compare_exchange_weak(inUse, inUse + bytes)) break;
  }
  cl_int err = CL_SUCCESS;
  // Never a zero-size buffer; a tiny host copy is padded, not over-read.
  unsigned char pad[4] = {0, 0, 0, 0};
  if (host && bytes < 4) {
    std::memcpy(pad, host, bytes);
    host = pad;
    flags &= ~cl_mem_flags(CL_MEM_USE_HOST_PTR);  // the pad does not outlive this call
  }
  if (host && !(flags & CL_MEM_USE_HOST_PTR)) flags |= CL_MEM_COPY_HOST_PTR;
  mem_ = clCreateBuffer(ctx.context(), flags, std::max<size_t>(bytes, 4), const_cast<void*>(host), &err);
  if (err != CL_SUCCESS) ctx.bytesInUse_ -= bytes;
  check(err, "clCreateBuffer");
}
Buffer::~Buffer() {
  if (mem_) {
    clReleaseMemObject(mem_);
    ctx_->bytesInUse_ -= bytes_;
  }
}
Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this != &o) {
    if (mem_) {
      clReleaseMemObject(mem_);
      ctx_->bytesInUse_ -= bytes_;
    }
    mem_ = o.mem_;
    bytes_ = o.bytes_;
    ctx_ = o.ctx_;
    o.mem_ = nullptr;
  }
  return *this;
}
void Buffer::write(Context& ctx, const void* src, size_t bytes, size_t offset) {
  check(clEnqueueWriteBuffer(ctx.queue(), mem_, CL_TRUE, offset, bytes, src, 0, nullptr, nullptr), "clEnqueueWriteBuffer");
}
void Buffer::read(Context& ctx, void* dst, size_t bytes, size_t offset) const {
  check(clEnqueueReadBuffer(ctx.queue(), mem_, CL_TRUE, offset, bytes, dst, 0, nullptr, nullptr), "clEnqueueReadBuffer");
}

Kernel::Kernel(cl_program program, const char* name) : name_(std::string("clSetKernelArg(") + name + ")") {
  cl_int err = CL_SUCCESS;
  kernel_ = clCreateKernel(program, name, &err);
  check(err, (std::string("clCreateKernel(") + name + ")").c_str());
}
Kernel::~Kernel() {
  if (kernel_) clReleaseKernel(kernel_);
}
void Kernel::run(Context& ctx, size_t n) {
  if (n == 0) return;
  cl_event ev = nullptr;
  // A fixed work-group size (kernels check their index against n): runtimes
  // such as PoCL compile a kernel once per local size, and one left to the
  // runtime changes with every volume size.
  const size_t local = ctx.workGroupSize();
  const size_t global = (n + local - 1) / local * local;
  check(clEnqueueNDRangeKernel(ctx.queue(), kernel_, 1, nullptr, &global, &local, 0, nullptr, ctx.profiling() ? &ev : nullptr),
        ("clEnqueueNDRangeKernel(" + name_.substr(15)).c_str());
  if (ev) {
    clWaitForEvents(1, &ev);
    cl_ulong a = 0, b = 0;
    clGetEventProfilingInfo(ev, CL_PROFILING_COMMAND_START, sizeof a, &a, nullptr);
    clGetEventProfilingInfo(ev, CL_PROFILING_COMMAND_END, sizeof b, &b, nullptr);
    clReleaseEvent(ev);
    ctx.addKernelTime(name_.substr(15), double(b - a) * 1e-6);
  }
}

} // namespace motiontf::ocl
