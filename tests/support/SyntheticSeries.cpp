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
  edit(*ff.getDataset());
  if (ff.saveFile(OFFilename(file.c_str()), EXS_LittleEndianExplicit).bad()) throw std::runtime_error("cannot save " + file.string());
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
