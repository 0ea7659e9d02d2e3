// motiontf pacs echo|find|get|store, and motiontf anonymise.
#include "Commands.h"

#include "Anonymiser.h"
#include "CommandSupport.h"
#include "CineLoader.h"
#include "DicomScanner.h"
#include "PacsNodes.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <iostream>

namespace fs = std::filesystem;

namespace motiontf::app {
namespace {

using dicom::net::PacsError;

// The node: a configured one by name, its fields overridden by what was given.
dicom::net::Node nodeFrom(const PacsArgs& a, const dicom::net::NodeConfig& config) {
  dicom::net::Node n;
  if (!a.node.empty()) {
    const auto* known = config.find(a.node);
    if (!known) {
      std::string names;
      for (const auto& k : config.nodes) names += (names.empty() ? "" : ", ") + k.name;
      throw PacsError("No PACS node is called '" + a.node + "' in " + dicom::net::defaultNodeConfigPath().string() +
                      (names.empty() ? std::string(" (it lists none)") : " (it lists " + names + ")") + ".");
    }
    n = *known;
  }
  if (!a.host.empty()) n.host = a.host;
  if (a.port > 0) n.port = a.port;
  if (!a.calledAet.empty()) n.aeTitle = a.calledAet;
  return n;
}

// Progress on stderr (progressPrinter): a terminal's line is kept when the
// work finished, wiped when it failed (the failure's sentence is then the
// only line).
class Progressive {
public:
  Progress progress{progressPrinter(44)};
  void finished() { finished_ = true; }
  ~Progressive() { finished_ ? endProgressLine() : wipeProgressLine(); }

private:
  bool finished_ = false;
  CancelOnSignals signals_{progress};  // Ctrl-C cancels: nothing is kept
};

std::string orDash(const std::string& s) { return s.empty() ? "-" : s; }
std::string count(int n) { return n < 0 ? "-" : std::to_string(n); }

int find(const PacsArgs& a, const dicom::net::Node& node, const dicom::net::LocalEntity& local) {
  dicom::net::StudyQuery q;
  q.dateFrom = a.dateFrom, q.dateTo = a.dateTo, q.modality = a.modality, q.description = a.description;
  nlohmann::json out = nlohmann::json::array();
  const auto studies = dicom::net::findStudies(node, local, q);
  std::vector<dicom::net::SeriesMatch> rows;
  for (const auto& s : studies)
    for (auto& r : dicom::net::findSeries(node, local, s.studyUid)) {
      if (!a.modality.empty() && r.modality != a.modality) continue;
      rows.push_back(std::move(r));
    }
  if (a.json) {
    for (const auto& r : rows)
      out.push_back({{"label", r.label}, {"date", r.date}, {"modality", r.modality}, {"series", r.number}, {"instances", r.instances},
                     {"description", r.description}, {"studyInstanceUid", r.studyUid}, {"seriesInstanceUid", r.seriesUid}});
    std::cout << out.dump(2) << "\n";
    return 0;
  }
  std::printf("%-12s %-8s %-4s %6s %9s  %-28s %s\n", "label", "date", "mod", "series", "instances", "description", "series instance UID");
  for (const auto& r : rows)
    std::printf("%-12s %-8s %-4s %6s %9s  %-28.28s %s\n", r.label.c_str(), orDash(r.date).c_str(), orDash(r.modality).c_str(),
                count(r.number).c_str(), count(r.instances).c_str(), orDash(r.description).c_str(), r.seriesUid.c_str());
  std::printf("%zu series in %zu studies at %s\n", rows.size(), studies.size(), node.describe().c_str());
  return 0;
}

} // namespace

int runPacs(const PacsArgs& a) {
  try {
    dicom::net::NodeConfig config = dicom::net::loadNodeConfig();
    const dicom::net::Node node = nodeFrom(a, config);
    dicom::net::LocalEntity local = config.local;
    if (!a.aet.empty()) local.aeTitle = a.aet;
    if (a.timeoutSeconds > 0) local.timeoutSeconds = a.timeoutSeconds;
    if (a.localPort > 0) local.port = a.localPort;
    if (a.action == "echo") {
      dicom::net::echo(node, local);
      std::printf("%s answers.\n", node.describe().c_str());
      return 0;
    }
    if (a.action == "find") return find(a, node, local);
    if (a.action == "get") {
      if (a.uid.empty() || a.out.empty()) throw PacsError("pacs get needs a Study or Series Instance UID and --out (the study store).");
      dicom::net::RetrieveOptions o;
      o.anonymise = a.anonymise;
      if (!a.mapping.empty()) {
        if (!a.anonymise) throw PacsError("--mapping keeps the UIDs of --anonymise; give both, or neither.");
        const fs::path m = fs::absolute(a.mapping).lexically_normal(), st = fs::absolute(a.out).lexically_normal();
        if (std::mismatch(st.begin(), st.end(), m.begin(), m.end()).first == st.end())
          throw PacsError(a.mapping.string() + ": keep the UID mapping outside the study store; it re-identifies the studies it would travel with.");
        try {
          requireWritableFolderFor(a.mapping);  // before the retrieval, not after it
        } catch (const std::invalid_argument& e) {
          throw PacsError(e.what());
        }
        o.mapping = a.mapping;
      }
      if (a.move) o.method = dicom::net::RetrieveOptions::Method::Move;
      dicom::net::RetrieveResult r;
      {
        Progressive p;
        r = dicom::net::retrieve(node, local, a.uid, a.out, p.progress, o);
        p.finished();
      }
      std::printf("Retrieved %zu instances of %s%s into %s\n", r.instances, r.label.c_str(), a.anonymise ? " (anonymised)" : "",
                  r.folder.c_str());
      if (r.skippedSeries)
        std::printf("  %zu series held no image the workstation takes (reports, presentation states, raw data) and were left out\n",
                    r.skippedSeries);
      const dicom::ScanResult scan = dicom::scanPath(r.folder);
      if (!scan.bestCine()) {
        std::cerr << "motiontf: " << r.label << " is in the store, but it is not a cine study: " << dicom::IdentityWithholder(scan)(dicom::explainNoCine(scan)) << "\n";
        return 2;
      }
      return 0;
    }
    if (a.action == "store") {
      if (a.files.empty()) throw PacsError("pacs store needs the DICOM files or folders to send.");
      std::size_t n = 0;
      {
        Progressive p;
        n = dicom::net::store(node, local, a.files, p.progress);
        p.finished();
      }
      std::printf("Stored %zu instances at %s\n", n, node.describe().c_str());
      return 0;
    }
    throw PacsError("Unknown pacs action '" + a.action + "' (echo, find, get or store).");
  } catch (const PacsError& e) {
    std::cerr << "motiontf: " << e.what() << "\n";
    return 2;
  } catch (const Cancelled&) {
    std::cerr << "motiontf: cancelled; nothing was kept.\n";
    return 130;
  }
}

int runAnonymise(const AnonymiseArgs& a) {
  try {
    requireNewFolder(a.out);
    if (!a.mapping.empty()) {
      const fs::path m = fs::absolute(a.mapping).lexically_normal(), o = fs::absolute(a.out).lexically_normal();
      if (std::mismatch(o.begin(), o.end(), m.begin(), m.end()).first == o.end())
        throw std::invalid_argument(a.mapping.string() + ": keep the UID mapping outside --out; it re-identifies the copy it would travel with.");
      requireWritableFolderFor(a.mapping);
    }
    dicom::Anonymiser anon(a.mapping);
    std::size_t n = 0;
    std::vector<std::string> leftOut;
    {
      Progressive p;
      n = anon.anonymiseFolder(a.in, a.out, p.progress, &leftOut);
      p.finished();
    }
    std::printf("Anonymised %zu instances into %s%s\n", n, a.out.c_str(),
                a.mapping.empty() ? "" : (" (UID mapping in " + a.mapping.string() + ": it re-identifies; keep it private)").c_str());
    if (!leftOut.empty())
      std::printf("  left out %zu %s, e.g. %s\n", leftOut.size(), leftOut.size() == 1 ? "file that is not a DICOM instance" : "files that are not DICOM instances",
                  withheldWithinFromAnyFile(a.in.string(), leftOut.front()).c_str());  // its name may carry the patient's ID
    return 0;
  } catch (const Cancelled&) {
    std::cerr << "motiontf: anonymise cancelled; " << a.out.string() << " was not written\n";
    return 130;
  } catch (const std::exception& e) {
    std::cerr << "motiontf: " << e.what() << "\n";
    return 2;
  }
}

} // namespace motiontf::app
