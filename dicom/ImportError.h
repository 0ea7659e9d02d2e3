#pragma once
#include <stdexcept>
#include <string>

namespace motiontf::dicom {

// One clear sentence naming the file (or series) and the problem, ready to
// be shown to the user as it is.
class ImportError : public std::runtime_error {
public:
  using std::runtime_error::runtime_error;
};

} // namespace motiontf::dicom
