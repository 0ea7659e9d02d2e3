#pragma once
// Where a stage runs, the same words for every stage that has an OpenCL
// kernel and a plain C++ twin (flow, ray cast, compose): Auto takes OpenCL
// when a device is usable and the reference otherwise.
namespace motiontf {

enum class Backend { Auto, OpenCL, Reference };

inline const char* backendName(Backend b) { return b == Backend::OpenCL ? "OpenCL" : b == Backend::Reference ? "reference" : "auto"; }

} // namespace motiontf
