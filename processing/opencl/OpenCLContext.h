#pragma once
// The project's one OpenCL context: device choice (a GPU if there is one,
// else PoCL's CPU device; MOTIONTF_OPENCL_DEVICE overrides), embedded kernel
// sources compiled once per process, and every OpenCL error turned into an
// exception naming the call and the error.
//
// Buffers are checked against the device's limits before they are made: a
// single buffer past its largest allocation, or more than its global memory in
// all, is refused with a sentence saying so. Two variables force smaller
// limits or failing builds, to see what a small or broken device does:
//   MOTIONTF_OPENCL_MEMORY_MB      the device's memory (and largest buffer), in MB
//   MOTIONTF_OPENCL_BUILD_OPTIONS  added to every kernel build
#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>

#include <atomic>
#include <cstddef>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>

namespace motiontf::ocl {

class OpenCLError : public std::runtime_error {
public:
  OpenCLError(const std::string& call, cl_int code);
  OpenCLError(cl_int code, const std::string& message);  // a sentence of our own
  cl_int code() const { return code_; }

private:
  cl_int code_;
};

const char* errorName(cl_int code);
// Throws OpenCLError("call", code) unless code is CL_SUCCESS.
void check(cl_int code, const char* call);

struct DeviceInfo {
  std::string platform, name, vendor, version, driver;
  std::string type;         // "GPU", "CPU", "accelerator"
  std::size_t globalMemoryBytes = 0;
  std::size_t maxAllocationBytes = 0;   // the largest single buffer
  unsigned computeUnits = 0;
  bool doublePrecision = false;
};

class Context {
public:
  // The process-wide context, created on first use. Returns nullptr when no
  // OpenCL platform or device is usable (or MOTIONTF_OPENCL_DEVICE=none);
  // unavailableReason() then says why in one sentence.
  static Context* shared();
  static std::string unavailableReason();

  cl_context context() const { return context_; }
  cl_command_queue queue() const { return queue_; }
  cl_device_id device() const { return device_; }
  const DeviceInfo& info() const { return info_; }
  std::size_t workGroupSize() const { return workGroupSize_; }

  // The program built from an embedded source ("kernels/lucas_kanade_3d.cl")
  // with the given options; built once per (source, options) and cached.
  cl_program program(const std::string& resource, const std::string& options = "");
  // A program from generated source (the ray caster compiles each transfer
  // function design into its kernel); cached by name, source and options.
  cl_program programFromSource(const std::string& name, const std::string& source, const std::string& options = "");
  // The same program if it is built already, else nullptr (never builds).
  cl_program builtProgram(const std::string& name, const std::string& source, const std::string& options = "");

  // MOTIONTF_OPENCL_PROFILE=1: kernel times summed per kernel, printed at exit.
  bool profiling() const { return profile_; }
  void addKernelTime(const std::string& kernel, double ms) {
    std::lock_guard lock(mutex_);
    kernelMs_[kernel] += ms;
  }

  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

private:
  Context() = default;
  cl_context context_ = nullptr;
  cl_command_queue queue_ = nullptr;
  cl_device_id device_ = nullptr;
  DeviceInfo info_;
  std::mutex mutex_;
  std::map<std::string, cl_program> programs_;
  std::mutex buildMutex_;  // held through a build: one at a time
  cl_program buildProgram(const std::string& name, const std::string& source, const std::string& options);
  bool profile_ = false;
  std::size_t workGroupSize_ = 64;
  std::map<std::string, double> kernelMs_;
  std::atomic<std::size_t> bytesInUse_{0};  // buffers made and not yet released, in bytes
  std::string extraBuildOptions_;
  friend class Buffer;
};

// RAII buffer.
class Buffer {
public:
  Buffer() = default;
  // hostData is copied, unless flags has CL_MEM_USE_HOST_PTR: then the buffer
  // is that memory (a CPU device reads it in place), which must outlive it.
  Buffer(Context& ctx, std::size_t bytes, cl_mem_flags flags = CL_MEM_READ_WRITE, const void* hostData = nullptr);
  ~Buffer();
  Buffer(Buffer&& o) noexcept : mem_(o.mem_), bytes_(o.bytes_), ctx_(o.ctx_) { o.mem_ = nullptr; }
  Buffer& operator=(Buffer&& o) noexcept;
  Buffer(const Buffer&) = delete;
  cl_mem get() const { return mem_; }
  std::size_t bytes() const { return bytes_; }
  void write(Context& ctx, const void* src, std::size_t bytes, std::size_t offset = 0);
  void read(Context& ctx, void* dst, std::size_t bytes, std::size_t offset = 0) const;

private:
  cl_mem mem_ = nullptr;
  std::size_t bytes_ = 0;
  Context* ctx_ = nullptr;
};

// RAII kernel with typed arguments.
class Kernel {
public:
  Kernel(cl_program program, const char* name);
  ~Kernel();
  Kernel(const Kernel&) = delete;
  template <typename T>
  Kernel& arg(cl_uint index, const T& value) {
    check(clSetKernelArg(kernel_, index, sizeof(T), &value), name_.c_str());
    return *this;
  }
  Kernel& arg(cl_uint index, const Buffer& b) { return arg(index, b.get()); }
  // Enqueues over a 1D range of `n` work items (local size chosen by the runtime).
  void run(Context& ctx, std::size_t n);

private:
  cl_kernel kernel_ = nullptr;
  std::string name_;
};

} // namespace motiontf::ocl
