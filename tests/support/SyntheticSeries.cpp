#include "SyntheticSeries.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

namespace motiontf::test {

Cine4D makeSyntheticCine(const SyntheticSpec& spec) {
  CineGeometry g;
  g.size = spec.size;
  g.spacingMm = spec.spacingMm;
  g.originMm = spec.originMm;
  if (spec.oblique) {
    // Orthonormal rows/columns of a tilted plane; normal = row x column.
    const double a = 0.6, b = 0.8;
    std::array<double, 3> r{a, b, 0}, c{-b * 0.5, a * 0.5, std::sqrt(0.75)};
    std::array<double, 3> n{r[1] * c[2] - r[2] * c[1], r[2] * c[0] - r[0] * c[2], r[0] * c[1] - r[1] * c[0]};
    for (int d = 0; d < 3; ++d) {
      g.direction[size_t(d) * 3 + 0] = r[size_t(d)];
      g.direction[size_t(d) * 3 + 1] = c[size_t(d)];
      g.direction[size_t(d) * 3 + 2] = n[size_t(d)];
    }
  }
  Cine4D cine(g);
  const auto& s = g.size;
  for (size_t t = 0; t < s[3]; ++t)
    for (size_t z = 0; z < s[2]; ++z)
      for (size_t y = 0; y < s[1]; ++y)
        for (size_t x = 0; x < s[0]; ++x)
          cine.phase(t)[(z * s[1] + y) * s[0] + x] = float(int((x * 7 + y * 131 + z * 1009 + t * 4001) % 30011) - 12000);
  cine.triggerTimesPerSliceMs.assign(s[2], {});
  for (size_t z = 0; z < s[2]; ++z)
    for (size_t t = 0; t < s[3]; ++t)
      cine.triggerTimesPerSliceMs[z].push_back(20.0 + double(t) * (spec.perSliceTriggerTimes ? 36.0 + double(z) : 40.0));
  cine.triggerTimesMs.clear();
  for (size_t t = 0; t < s[3]; ++t) {
    double m = 0;
    for (size_t z = 0; z < s[2]; ++z) m += cine.triggerTimesPerSliceMs[z][t] / double(s[2]);
    cine.triggerTimesMs.push_back(m);
  }
  return cine;
}

void editDicomFile(const std::filesystem::path& file, const std::function<void(DcmDataset&)>& edit) {
  DcmFileFormat ff;
  if (ff.loadFile(OFFilename(file.c_str())).bad()) throw std::runtime_error("cannot load " + file.string());
  // Large values (pixel data) are read lazily from the file, which saving in place truncates first.
  ff.loadAllDataIntoMemory();
  edit(*ff.getDataset());
  if (ff.saveFile(OFFilename(file.c_str()), EXS_LittleEndianExplicit).bad()) throw std::runtime_error("cannot save " + file.string());
}

std::vector<std::vector<std::filesystem::path>> copyAsSeriesPerSlice(const std::filesystem::path& from, const std::filesystem::path& to,
                                                                     bool folderPerSeries) {
  struct File {
    std::filesystem::path path;
    long instance;
    std::string position;
  };
  std::vector<File> files;
  for (const auto& e : std::filesystem::directory_iterator(from)) {
    if (!e.is_regular_file()) continue;
    DcmFileFormat ff;
    if (ff.loadFile(OFFilename(e.path().c_str()), EXS_Unknown, EGL_noChange, 4096).bad()) continue;
    Sint32 instance = 0;
    OFString position;
    ff.getDataset()->findAndGetSint32(DCM_InstanceNumber, instance);
    ff.getDataset()->findAndGetOFStringArray(DCM_ImagePositionPatient, position);
    files.push_back({e.path(), long(instance), position.c_str()});
  }
  std::sort(files.begin(), files.end(), [](const File& a, const File& b) { return a.instance < b.instance; });
  std::vector<std::vector<std::filesystem::path>> out;
  std::string seriesUid, position;
  for (const File& f : files) {
    if (out.empty() || f.position != position) {
      position = f.position;
      char uid[100];
      seriesUid = dcmGenerateUniqueIdentifier(uid, SITE_SERIES_UID_ROOT);
      out.emplace_back();
    }
    const int number = 100 + int(out.size()) - 1;
    const auto folder = folderPerSeries ? to / ("se" + std::to_string(number)) : to;
    std::filesystem::create_directories(folder);
    const auto copy = folder / f.path.filename();
    std::filesystem::copy_file(f.path, copy, std::filesystem::copy_options::overwrite_existing);
    editDicomFile(copy, [&](DcmDataset& d) {
      d.putAndInsertString(DCM_SeriesInstanceUID, seriesUid.c_str());
      d.putAndInsertString(DCM_SeriesNumber, std::to_string(number).c_str());
    });
    out.back().push_back(copy);
  }
  return out;
}

std::vector<std::filesystem::path> shuffleNames(const std::vector<std::filesystem::path>& files, unsigned seed) {
  std::vector<size_t> perm(files.size());
  for (size_t i = 0; i < perm.size(); ++i) perm[i] = i;
  std::mt19937 rng(seed);
  std::shuffle(perm.begin(), perm.end(), rng);
  std::vector<std::filesystem::path> out;
  for (size_t i = 0; i < files.size(); ++i) {
    auto p = files[i].parent_path() / ("x" + std::to_string(perm[i] * 7919 % 100003) + ".tmpname");
    std::filesystem::rename(files[i], p);
    out.push_back(p);
  }
  for (auto& p : out) {
    auto q = p;
    q.replace_extension("");  // no extension, as many PACS exports
    std::filesystem::rename(p, q);
    p = q;
  }
  return out;
}

} // namespace motiontf::test
