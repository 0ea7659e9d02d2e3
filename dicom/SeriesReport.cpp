#include "SeriesReport.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <sstream>

namespace motiontf::dicom {
namespace {

std::string fixed(double v, int p) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", p, v);
  return b;
}

nlohmann::json seriesJson(const ScanResult& scan, const SeriesScan& s, bool selected, const IdentityWithholder& withheld) {
  const CineLayout& L = s.layout;
  nlohmann::json j;
  j["seriesNumber"] = s.seriesNumber ? nlohmann::json(*s.seriesNumber) : nlohmann::json(nullptr);
  j["seriesInstanceUid"] = s.seriesInstanceUid;
  j["studyLabel"] = s.studyLabel;
  j["description"] = s.description;
  j["modality"] = s.modality;
  j["sopClass"] = s.sopClassName;
  j["transferSyntax"] = s.transferSyntaxName;
  j["files"] = s.fileCount;
  j["images"] = s.images.size();
  j["folders"] = s.folders.size();
  j["rows"] = L.rows;
  j["columns"] = L.columns;
  j["slicePositions"] = L.slicePositions;
  j["phases"] = L.phases;
  j["pixelSpacingMm"] = L.pixelSpacingMm[0] > 0 ? nlohmann::json{{"row", L.pixelSpacingMm[0]}, {"column", L.pixelSpacingMm[1]}}
                                                : nlohmann::json(nullptr);
  j["sliceSpacingMm"] = L.usable ? nlohmann::json(L.sliceSpacingMm) : nlohmann::json(nullptr);
  j["sliceSpacingFromHeader"] = L.sliceSpacingFromHeader;
  j["triggerTimeRangeMs"] = L.triggerMinMs ? nlohmann::json{{"min", *L.triggerMinMs}, {"max", *L.triggerMaxMs}} : nlohmann::json(nullptr);
  j["triggerTimesPresent"] = L.triggerTimesPresent;
  j["usableCine"] = L.usable;
  j["carriesIdentity"] = s.carriesIdentity;
  j["problem"] = L.usable ? nlohmann::json(nullptr) : nlohmann::json(withheld(relativeText(scan, L.problem)));
  j["warnings"] = nlohmann::json::array();
  for (const auto& w : L.warnings) j["warnings"].push_back(withheld(relativeText(scan, w)));
  j["selected"] = selected;
  // A stack gathered from single-slice series: its members, in slice order.
  j["stackOf"] = nlohmann::json::array();
  for (std::size_t k = 0; k < s.stackOf.size(); ++k)
    j["stackOf"].push_back({{"seriesInstanceUid", s.stackOf[k]},
                            {"seriesNumber", s.stackNumbers[k] ? nlohmann::json(*s.stackNumbers[k]) : nlohmann::json(nullptr)}});
  return j;
}

} // namespace

std::string relative(const ScanResult& scan, const std::filesystem::path& p) {
  std::error_code ec;
  if (std::filesystem::is_directory(scan.root, ec)) {
    auto r = std::filesystem::relative(p, scan.root, ec);
    if (!ec && !r.empty()) return r.string();
  }
  return p.filename().string();
}

std::string relativeText(const ScanResult& scan, std::string text) {
  std::error_code ec;
  if (!std::filesystem::is_directory(scan.root, ec)) return text;
  std::string root = scan.root.string();
  if (!root.empty() && root.back() != '/') root += '/';
  for (size_t at; (at = text.find(root)) != std::string::npos;) text.erase(at, root.size());
  return text;
}

nlohmann::json scanToJson(const ScanResult& scan) {
  const IdentityWithholder withheld(scan);
  nlohmann::json j;
  j["filesExamined"] = scan.filesExamined;
  const SeriesScan* best = scan.bestCine();
  j["series"] = nlohmann::json::array();
  for (const auto& s : scan.series) j["series"].push_back(seriesJson(scan, s, &s == best, withheld));
  j["selectedSeriesInstanceUid"] = best ? nlohmann::json(best->seriesInstanceUid) : nlohmann::json(nullptr);
  j["refusedFiles"] = nlohmann::json::array();
  for (const auto& p : scan.problems)
    j["refusedFiles"].push_back({{"file", withheld(relative(scan, p.path))}, {"reason", withheld(relativeText(scan, p.reason))}});
  j["skippedFiles"] = nlohmann::json::array();
  for (const auto& p : scan.skipped)
    j["skippedFiles"].push_back({{"file", withheld(relative(scan, p.path))}, {"reason", withheld(relativeText(scan, p.reason))}});
  return j;
}

std::string identityNote(const SeriesScan& s, const std::string& remedy) {
  return "note: " + seriesName(s) + " still carries a patient name or ID and is not marked de-identified; " + remedy + ".";
}

std::string scanToText(const ScanResult& scan) {
  const IdentityWithholder withheld(scan);
  std::ostringstream o;
  const SeriesScan* best = scan.bestCine();
  // The root is not echoed: folder names of real studies often repeat the
  // patient ID (Sunnybrook's do). Files are named relative to the root, and
  // what names them withholds what repeats a series' patient identity.
  const auto stacks = std::count_if(scan.series.begin(), scan.series.end(), [](const SeriesScan& s) { return s.isStack(); });
  o << "Scanned " << scan.filesExamined << " files, " << scan.series.size() - std::size_t(stacks) << " image series, ";
  if (stacks) o << stacks << (stacks == 1 ? " stack" : " stacks") << " of single-slice series, ";
  o << scan.problems.size() << " refused, " << scan.skipped.size() << " skipped.\n";
  if (!scan.series.empty()) {
    char line[512];
    std::snprintf(line, sizeof line, "\n  %-7s %-12s %-4s %-22s %-11s %6s %6s  %-15s %8s  %-17s %s\n", "Series", "Study", "Mod",
                  "Description", "Matrix", "Slices", "Phases", "Pixel (mm)", "Gap (mm)", "Trigger (ms)", "Cine");
    o << line;
    for (const auto& s : scan.series) {
      const CineLayout& L = s.layout;
      std::string desc = s.description.empty() ? "(none)" : s.description;
      if (desc.size() > 22) desc = desc.substr(0, 21) + "~";
      std::string matrix = std::to_string(L.columns) + " x " + std::to_string(L.rows);
      std::string px = L.pixelSpacingMm[0] > 0 ? fixed(L.pixelSpacingMm[1], 3) + " x " + fixed(L.pixelSpacingMm[0], 3) : "-";
      std::string gap = L.usable ? fixed(L.sliceSpacingMm, 2) + (L.sliceSpacingFromHeader ? "*" : "") : "-";
      std::string trig = L.triggerMinMs ? fixed(*L.triggerMinMs, 1) + " - " + fixed(*L.triggerMaxMs, 1) : "-";
      std::string cine = L.usable ? (&s == best ? "yes (selected)" : "yes") : "no";
      std::snprintf(line, sizeof line, "  %-7s %-12s %-4s %-22s %-11s %6d %6d  %-15s %8s  %-17s %s\n",
                    seriesLabel(s).c_str(), s.studyLabel.c_str(), s.modality.c_str(),
                    desc.c_str(), matrix.c_str(), L.slicePositions, L.phases, px.c_str(), gap.c_str(), trig.c_str(), cine.c_str());
      o << line;
    }
    bool footnote = false;
    for (const auto& s : scan.series) {
      if (!s.layout.usable)
        o << "  " << seriesName(s) << (s.isStack() ? " does not make one stack: " : " is not a cine: ") << withheld(relativeText(scan, s.layout.problem)) << "\n";
      for (const auto& w : s.layout.warnings)
        o << "  " << seriesName(s) << ": " << withheld(relativeText(scan, w)) << "\n";
      footnote = footnote || (s.layout.usable && s.layout.sliceSpacingFromHeader);
    }
    for (const auto& s : scan.series)
      if (s.carriesIdentity) {
        o << "  " << identityNote(s, "`motiontf anonymise FOLDER --out COPY` writes an anonymised copy") << "\n";
        break;
      }
    if (footnote) o << "  * single slice position: spacing taken from Spacing Between Slices / Slice Thickness\n";
  }
  if (!scan.problems.empty()) {
    o << "\nRefused files:\n";
    for (const auto& p : scan.problems) o << "  " << withheld(relative(scan, p.path) + " " + relativeText(scan, p.reason)) << "\n";
  }
  if (!scan.skipped.empty()) {
    o << "\nSkipped files:\n";
    for (const auto& p : scan.skipped) o << "  " << withheld(relative(scan, p.path) + " " + relativeText(scan, p.reason)) << "\n";
  }
  return o.str();
}

} // namespace motiontf::dicom
