#pragma once
// Cohort runs: one study per `motiontf process` call (idempotent, its own
// output folder with summary.json and a done-marker), many through
// `motiontf batch` on one machine, or through a workflow engine or a
// scheduler (workflow/) that calls `process` per study. What they share:
// finding the studies below a folder, the exit codes, and the cohort's
// summary.csv gathered from the studies' summary.json files.
#include "StudyLabel.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace motiontf::app {

// Exit codes of `motiontf process`.
enum ProcessExit : int {
  kProcessDone = 0,        // done now, or already done with the same inputs and parameters
  kProcessBadInput = 2,    // the study (or an option) was refused; summary.json says why
  kProcessInternal = 3,    // something failed that is not the input's fault; summary.json says what
  kProcessCancelled = 130  // SIGINT or SIGTERM: nothing of this run is left behind
};

struct ProcessArgs;

// The request of a `process` run, before any study is read: its designs,
// format and loop options. Throws std::invalid_argument with the sentence
// that refuses it. `batch` asks it once for all its studies.
void checkProcessRequest(const ProcessArgs& a);

// The files a study's output folder holds besides its loops.
inline constexpr const char* kSummaryFile = "summary.json";
inline constexpr const char* kDoneMarker = ".motiontf-done.json";

struct StudyFolder {
  std::filesystem::path folder;   // what `process` is given
  std::string name;               // the folder relative to its root (`process` withholds it when it repeats patient identity)
  std::string label;              // the output folder's name: the study's pseudonym, or unread-<hash>
};

// Every study below the roots: a study is the topmost folder that directly
// holds DICOM files (a DICM marker at byte 128, or a .dcm/.ima name);
// everything below it is part of it. Hidden folders are skipped. Studies of
// one Study Instance UID found in several folders get -2, -3 ... after the
// label; a folder whose files give no UID is labelled unread-<hash of its
// path> and left for `process` to refuse with its reason. `exclude` (the
// cohort's output folder) and everything below it is not searched.
std::vector<StudyFolder> findStudies(const std::vector<std::filesystem::path>& roots, const std::filesystem::path& exclude = {});

// OUT/summary.csv from OUT/*/summary.json, one row per study (sorted by
// label), written atomically. Returns the number of rows.
std::size_t writeCohortSummary(const std::filesystem::path& out);

// A hidden file or folder (".name"): skipped when studies are searched and fingerprinted.
inline bool isHidden(const std::filesystem::path& p) { return !p.filename().empty() && p.filename().string()[0] == '.'; }

// Fingerprints and labels of the cohort commands.
using dicom::fnv1a;

// A JSON file, or null when it is missing or not JSON.
nlohmann::json readJsonFile(const std::filesystem::path& file);

// A study folder's state in OUT: "done", "failed: bad input",
// "failed: internal", or "" when it has no summary yet.
std::string studyStatus(const std::filesystem::path& studyOut);

} // namespace motiontf::app
