#pragma once
// The series table of a scan, as text for people and JSON for scripts.
// Neither ever contains patient name, ID or birth date: nothing here reads them.
#include "DicomScanner.h"

#include <nlohmann/json_fwd.hpp>
#include <string>

namespace motiontf::dicom {

nlohmann::json scanToJson(const ScanResult& scan);
std::string scanToText(const ScanResult& scan);
// One sentence for a series that still carries identity (SeriesScan::carriesIdentity), naming none
// of it, ending with what to do about it (`remedy`).
std::string identityNote(const SeriesScan& series, const std::string& remedy);

// A path (or every path inside a message) relative to the scanned folder.
std::string relative(const ScanResult& scan, const std::filesystem::path& p);
std::string relativeText(const ScanResult& scan, std::string text);

} // namespace motiontf::dicom
