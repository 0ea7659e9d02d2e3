#pragma once
// DICOM networking with a research PACS (DCMTK's dcmnet): verification
// (C-ECHO), query at study and series level (C-FIND, study root), retrieval
// into the local study store (C-GET, or C-MOVE to our own storage SCP) and
// storage of our results (C-STORE). Every failure is a PacsError with one
// sentence that names the node and what went wrong.
//
// Identity: studies are shown and stored under their pseudonymous label
// (StudyLabel.h). No match carries a patient attribute; a description that
// repeats the patient's name, ID or birth date is withheld.
#include "Progress.h"

#include <cstddef>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace motiontf::dicom::net {

// A remote application entity.
struct Node {
  std::string name;             // what the user calls it (the configuration's key)
  std::string aeTitle = "ORTHANC";
  std::string host = "127.0.0.1";
  int port = 4242;
  std::string describe() const; // "ORTHANC at 127.0.0.1:4242"
};

// This workstation's side.
struct LocalEntity {
  std::string aeTitle = "MOTIONTF";
  int port = 0;                 // our storage SCP for C-MOVE (0: C-MOVE unavailable)
  int timeoutSeconds = 30;      // connection, association and each message
};

class PacsError : public std::runtime_error {
public:
  using std::runtime_error::runtime_error;
};

struct StudyQuery {
  std::string dateFrom, dateTo;   // YYYYMMDD, either may be empty
  std::string modality;           // e.g. MR (matched against Modalities in Study)
  std::string description;        // substring of the study description (case as the node matches it)
  std::string studyUid;           // one study only
};

struct StudyMatch {
  std::string label, studyUid, date, modalities, description;
  int series = -1, instances = -1;  // -1: the node did not say
};

struct SeriesMatch {
  std::string label, studyUid, seriesUid, date, modality, description;
  int number = -1, instances = -1;
};

void echo(const Node& node, const LocalEntity& local);
std::vector<StudyMatch> findStudies(const Node& node, const LocalEntity& local, const StudyQuery& query);
std::vector<SeriesMatch> findSeries(const Node& node, const LocalEntity& local, const std::string& studyUid,
                                    const std::string& seriesUid = "");
// The same, cancelled by `progress` at once, a wait on a silent node
// included (Cancelled is thrown), as retrieve and store are.
void echo(const Node& node, const LocalEntity& local, Progress& progress);
std::vector<StudyMatch> findStudies(const Node& node, const LocalEntity& local, const StudyQuery& query, Progress& progress);
std::vector<SeriesMatch> findSeries(const Node& node, const LocalEntity& local, const std::string& studyUid, const std::string& seriesUid,
                                    Progress& progress);

struct RetrieveOptions {
  enum class Method { Get, Move } method = Method::Get;
  bool anonymise = false;        // de-identify each instance on its way in (Anonymiser.h)
  std::filesystem::path mapping; // with anonymise: the UID mapping (read if it exists, saved), so that
                                 // retrievals of one study's series, or of it again, agree on its new UIDs
  std::string studyUid;          // the study of the UID, when known (a series is then asked for under it)
};

struct RetrieveResult {
  std::filesystem::path folder;  // store/<label>: the study's folder
  std::string label;
  std::size_t instances = 0;     // received in this retrieval
  std::size_t skippedSeries = 0; // series with nothing of a kind the workstation takes (reports, raw data)
};

// Retrieves a study or one series (`uid` is either; the node is asked which)
// into store/<label>/<series folder>/, series by series. Nothing appears
// there until every instance has arrived: instances land in a hidden folder
// of the store that is renamed into place at the end (a new study in one
// rename), and removed on any failure or cancel. Only instances of the study
// and series asked for are taken. Progress: instances received of expected.
RetrieveResult retrieve(const Node& node, const LocalEntity& local, const std::string& uid,
                        const std::filesystem::path& store, Progress& progress = Progress::none(),
                        const RetrieveOptions& options = {});

// Sends DICOM files (folders are searched) to the node. Returns how many
// were stored; a refused instance is an error.
std::size_t store(const Node& node, const LocalEntity& local, const std::vector<std::filesystem::path>& paths,
                  Progress& progress = Progress::none());

// The folder of one series inside a study folder of the store.
std::string seriesFolderName(int seriesNumber, const std::string& seriesUid);

} // namespace motiontf::dicom::net
