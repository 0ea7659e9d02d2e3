#include "SunnybrookContours.h"

#include "CineLoader.h"
#include "DicomScanner.h"
#include "Trilinear.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <regex>
#include <sstream>
#include <stdexcept>

namespace fs = std::filesystem;

namespace motiontf::bench {
namespace {

Polygon readContour(const fs::path& file) {
  std::ifstream in(file);
  Polygon p;
  double x, y;
  while (in >> x >> y) p.push_back({x, y});
  if (p.size() < 3) throw std::runtime_error(file.string() + " holds fewer than three contour points.");
  return p;
}

std::string originalId(const fs::path& finalData, const std::string& patient) {
  std::ifstream in(finalData / "link.csv");
  if (!in) throw std::runtime_error((finalData / "link.csv").string() + " cannot be read.");
  std::string line;
  while (std::getline(in, line)) {
    const auto comma = line.find(',');
    if (comma != std::string::npos && line.substr(0, comma) == patient) {
      std::string id = line.substr(comma + 1);
      while (!id.empty() && (id.back() == '\r' || id.back() == ' ')) id.pop_back();
      return id;
    }
  }
  throw std::runtime_error((finalData / "link.csv").string() + " does not list " + patient + ".");
}

// Distance from a point to a closed polygon's boundary.
double distanceToPolygon(const Point2& q, const Polygon& p) {
  double best = 1e300;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Point2& a = p[i];
    const Point2& b = p[(i + 1) % p.size()];
    const double dx = b[0] - a[0], dy = b[1] - a[1];
    const double l2 = dx * dx + dy * dy;
    double t = l2 > 0 ? ((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / l2 : 0;
    t = std::clamp(t, 0.0, 1.0);
    best = std::min(best, std::hypot(q[0] - a[0] - t * dx, q[1] - a[1] - t * dy));
  }
  return best;
}

std::array<float, 3> sampleField(const std::vector<float>& f, const CineGeometry& g, const Point3& p) {
  double v[3];
  flow::sampleTrilinear<3>(f.data(), {g.size[0], g.size[1], g.size[2]}, p[0], p[1], p[2], v);
  return {float(v[0]), float(v[1]), float(v[2])};
}

} // namespace

ContouredStudy loadContouredStudy(const fs::path& finalData, const std::string& patient) {
  const fs::path dicoms = finalData / "dicoms" / patient;
  const fs::path contours = finalData / "contourfiles" / originalId(finalData, patient);
  if (!fs::is_directory(dicoms)) throw std::runtime_error(dicoms.string() + " is not a folder.");
  if (!fs::is_directory(contours)) throw std::runtime_error(contours.string() + " is not a folder.");
  const dicom::ScanResult scan = dicom::scanPath(dicoms);
  const dicom::SeriesScan* series = scan.bestCine();
  if (!series) throw std::runtime_error(dicoms.string() + ": " + dicom::explainNoCine(scan));
  ContouredStudy s;
  s.patient = patient;
  s.cine = dicom::loadCine(*series);
  // Image number (the file name n.dcm) -> (slice position, phase).
  std::map<int, std::pair<std::size_t, std::size_t>> where;
  const auto& L = series->layout;
  for (std::size_t z = 0; z < L.recordIndex.size(); ++z)
    for (std::size_t t = 0; t < L.recordIndex[z].size(); ++t) {
      const fs::path& file = series->images[size_t(L.recordIndex[z][t])].path;
      try {
        where[std::stoi(file.stem().string())] = {z, t};
      } catch (...) {
      }
    }
  struct Drawn { std::size_t phase; Polygon p; };
  std::map<std::size_t, std::vector<Drawn>> inner, outer;
  const std::regex name(R"(IM-\d+-(\d+)-([io])contour-manual\.txt)");
  for (const char* sub : {"i-contours", "o-contours"}) {
    if (!fs::is_directory(contours / sub)) continue;
    for (const auto& e : fs::directory_iterator(contours / sub)) {
      std::smatch m;
      const std::string fn = e.path().filename().string();
      if (!std::regex_match(fn, m, name)) continue;
      const int image = std::stoi(m[1].str());
      auto it = where.find(image);
      if (it == where.end()) throw std::runtime_error(e.path().string() + " names image " + std::to_string(image) + ", which the series does not hold.");
      (m[2].str() == "i" ? inner : outer)[it->second.first].push_back({it->second.second, readContour(e.path())});
    }
  }
  for (auto& [z, list] : inner) {
    if (list.size() != 2) continue;  // a pair is needed to judge motion
    ContouredSlice c;
    c.slice = z;
    const bool firstLarger = polygonAreaPx(list[0].p) >= polygonAreaPx(list[1].p);
    const Drawn& ed = firstLarger ? list[0] : list[1];
    const Drawn& es = firstLarger ? list[1] : list[0];
    c.edPhase = ed.phase, c.esPhase = es.phase, c.edInner = ed.p, c.esInner = es.p;
    if (auto o = outer.find(z); o != outer.end() && !o->second.empty()) c.outer = o->second.front().p, c.outerPhase = o->second.front().phase;
    s.slices.push_back(std::move(c));
  }
  std::sort(s.slices.begin(), s.slices.end(), [](auto& a, auto& b) { return a.slice < b.slice; });
  if (s.slices.empty()) throw std::runtime_error(contours.string() + " holds no slice with both an end-diastolic and an end-systolic inner contour.");
  // Base, mid, apex: thirds of the contoured slices; the base is the end with the larger cavity.
  const std::size_t n = s.slices.size();
  const bool baseFirst = polygonAreaPx(s.slices.front().edInner) >= polygonAreaPx(s.slices.back().edInner);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t fromBase = baseFirst ? i : n - 1 - i;
    s.slices[i].region = fromBase * 3 < n ? "base" : fromBase * 3 < 2 * n ? "mid" : "apex";
  }
  return s;
}

ContouredStudy degradeStudy(const ContouredStudy& s, const Degradation& d) {
  const CineGeometry& g = s.cine.geometry();
  const std::size_t k = std::max<std::size_t>(1, d.binInPlane);
  if (g.size[0] / k < 8 || g.size[1] / k < 8) throw std::runtime_error("binning " + std::to_string(k) + " leaves too few pixels per row");
  // The phases kept: every contour phase; of the others every other one,
  // so that no two phases in a row are left out (round the cycle too).
  const std::size_t nt = g.size[3];
  std::vector<std::size_t> kept;
  {
    std::set<std::size_t> needed;
    for (const auto& c : s.slices) {
      needed.insert(c.edPhase), needed.insert(c.esPhase);
      if (!c.outer.empty()) needed.insert(c.outerPhase);
    }
    std::vector<bool> keep(nt, true);
    if (d.dropPhases)
      for (std::size_t t = 0; t < nt; ++t)
        keep[t] = needed.count(t) || (t > 0 && !keep[t - 1]) || (t + 1 == nt && !keep[0]);
    for (std::size_t t = 0; t < nt; ++t)
      if (keep[t]) kept.push_back(t);
  }
  CineGeometry h = g;
  h.size = {g.size[0] / k, g.size[1] / k, g.size[2], kept.size()};
  h.spacingMm = {g.spacingMm[0] * double(k), g.spacingMm[1] * double(k), g.spacingMm[2]};
  // The new voxel centre is the mean of the old centres it covers.
  const double centre = 0.5 * double(k - 1);
  for (std::size_t a = 0; a < 3; ++a) h.originMm[a] = g.originMm[a] + g.direction[a * 3 + 0] * centre * g.spacingMm[0] + g.direction[a * 3 + 1] * centre * g.spacingMm[1];
  ContouredStudy r;
  r.patient = s.patient;
  r.cine = Cine4D(h);
  std::mt19937 rng(d.seed);
  // Each slice's shift (pixels of the output grid), drawn before the noise.
  std::vector<std::array<int, 2>> shift(h.size[2], {0, 0});
  if (d.sliceShift > 0) {
    std::uniform_int_distribution<int> pick(-d.sliceShift, d.sliceShift);
    for (auto& sh : shift) {
      const int sx = pick(rng), sy = pick(rng);
      sh = {sx, sy};
    }
  }
  std::normal_distribution<double> noise(0.0, d.noiseSigma > 0 ? d.noiseSigma : 1.0);
  // Output pixel v along an axis of n shows what the unshifted slice held at v - by (edges repeat).
  const auto from = [](std::size_t v, int by, std::size_t n) { return std::size_t(std::clamp(long(v) - long(by), 0L, long(n) - 1)); };
  for (std::size_t nt2 = 0; nt2 < kept.size(); ++nt2) {
    const float* src = s.cine.phase(kept[nt2]);
    float* dst = r.cine.phase(nt2);
    for (std::size_t z = 0; z < h.size[2]; ++z)
      for (std::size_t y = 0; y < h.size[1]; ++y)
        for (std::size_t x = 0; x < h.size[0]; ++x) {
          const std::size_t xs = from(x, shift[z][0], h.size[0]), ys = from(y, shift[z][1], h.size[1]);
          double sum = 0;
          for (std::size_t dy = 0; dy < k; ++dy)
            for (std::size_t dx = 0; dx < k; ++dx) sum += src[(z * g.size[1] + ys * k + dy) * g.size[0] + xs * k + dx];
          double v = sum / double(k * k);
          if (d.noiseSigma > 0) {
            const double real = noise(rng), imaginary = noise(rng);
            v = std::hypot(v + real, imaginary);
          }
          dst[(z * h.size[1] + y) * h.size[0] + x] = float(v);
        }
  }
  for (std::size_t t : kept) {
    if (t < s.cine.triggerTimesMs.size()) r.cine.triggerTimesMs.push_back(s.cine.triggerTimesMs[t]);
  }
  for (const auto& perSlice : s.cine.triggerTimesPerSliceMs) {
    std::vector<double> row;
    for (std::size_t t : kept)
      if (t < perSlice.size()) row.push_back(perSlice[t]);
    r.cine.triggerTimesPerSliceMs.push_back(std::move(row));
  }
  r.cine.triggerTimesFromHeader = s.cine.triggerTimesFromHeader;
  r.cine.rrIntervalMs = s.cine.rrIntervalMs;
  r.cine.studyLabel = s.cine.studyLabel;
  r.cine.seriesInstanceUid = s.cine.seriesInstanceUid + ".degraded";
  auto newPhase = [&](std::size_t t) { return std::size_t(std::find(kept.begin(), kept.end(), t) - kept.begin()); };
  auto scaled = [&](const Polygon& p, std::size_t slice) {
    Polygon q;
    for (const auto& pt : p) q.push_back({(pt[0] - centre) / double(k) + shift[slice][0], (pt[1] - centre) / double(k) + shift[slice][1]});
    return q;
  };
  for (const auto& c : s.slices) {
    ContouredSlice n = c;
    n.edPhase = newPhase(c.edPhase), n.esPhase = newPhase(c.esPhase), n.outerPhase = newPhase(c.outerPhase);
    n.edInner = scaled(c.edInner, c.slice), n.esInner = scaled(c.esInner, c.slice), n.outer = scaled(c.outer, c.slice);
    r.slices.push_back(std::move(n));
  }
  return r;
}

PhaseFields imageAxisFields(const MotionField4D& field) {
  PhaseFields f;
  for (std::size_t t = 0; t < field.geometry.size[3]; ++t) f.push_back(field.phaseInImageAxes(t));
  return f;
}

std::vector<Point3> propagate(std::vector<Point3> pts, std::size_t from, std::size_t to, const PhaseFields& fields, const CineGeometry& g) {
  const std::size_t nt = g.size[3];
  for (std::size_t t = from; t != to; t = (t + 1) % nt)
    for (auto& p : pts) {
      const auto u = sampleField(fields[t], g, p);
      for (int d = 0; d < 3; ++d) p[size_t(d)] += double(u[size_t(d)]) / g.spacingMm[size_t(d)];
    }
  return pts;
}

std::vector<Point3> onSlice(const Polygon& p, std::size_t slice) {
  std::vector<Point3> out;
  for (const auto& q : p) out.push_back({q[0], q[1], double(slice)});
  return out;
}

double polygonAreaPx(const Polygon& p) {
  double a = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const auto& u = p[i];
    const auto& v = p[(i + 1) % p.size()];
    a += u[0] * v[1] - v[0] * u[1];
  }
  return std::abs(a) / 2;
}

bool insidePolygon(const Polygon& p, double x, double y) {
  bool in = false;
  for (std::size_t i = 0, j = p.size() - 1; i < p.size(); j = i++)
    if ((p[i][1] > y) != (p[j][1] > y) && x < (p[j][0] - p[i][0]) * (y - p[i][1]) / (p[j][1] - p[i][1]) + p[i][0]) in = !in;
  return in;
}

ContourError compareContours(const std::vector<Point3>& carried, const Polygon& expert, const CineGeometry& g) {
  // In mm in the image plane (pixel spacing may differ between the two axes).
  const double sx = g.spacingMm[0], sy = g.spacingMm[1];
  Polygon a, b;
  for (const auto& p : carried) a.push_back({p[0] * sx, p[1] * sy});
  for (const auto& p : expert) b.push_back({p[0] * sx, p[1] * sy});
  ContourError e;
  double sum = 0, hd = 0;
  for (const auto& q : a) {
    const double d = distanceToPolygon(q, b);
    sum += d, hd = std::max(hd, d);
  }
  for (const auto& q : b) {
    const double d = distanceToPolygon(q, a);
    sum += d, hd = std::max(hd, d);
  }
  e.meanMm = sum / double(a.size() + b.size());
  e.hausdorffMm = hd;
  // Dice on a 0.1 mm raster of the joint bounding box.
  double lo[2] = {1e300, 1e300}, hi[2] = {-1e300, -1e300};
  for (const auto* poly : {&a, &b})
    for (const auto& q : *poly)
      for (int d = 0; d < 2; ++d) lo[d] = std::min(lo[d], q[size_t(d)]), hi[d] = std::max(hi[d], q[size_t(d)]);
  const double step = 0.1;
  std::size_t ia = 0, ib = 0, both = 0;
  for (double y = lo[1] + step / 2; y < hi[1]; y += step)
    for (double x = lo[0] + step / 2; x < hi[0]; x += step) {
      const bool pa = insidePolygon(a, x, y), pb = insidePolygon(b, x, y);
      ia += pa, ib += pb, both += pa && pb;
    }
  e.dice = ia + ib ? 2.0 * double(both) / double(ia + ib) : 0;
  return e;
}

double massConcentration(const std::vector<float>& v, const CineGeometry& g, std::size_t slice, const Polygon& outer) {
  const std::size_t nx = g.size[0], ny = g.size[1];
  double inMass = 0, allMass = 0;
  std::size_t inArea = 0;
  for (std::size_t y = 0; y < ny; ++y)
    for (std::size_t x = 0; x < nx; ++x) {
      const double m = std::max(0.0f, std::isfinite(v[(slice * ny + y) * nx + x]) ? v[(slice * ny + y) * nx + x] : 0.0f);
      allMass += m;
      if (insidePolygon(outer, double(x), double(y))) inMass += m, ++inArea;
    }
  if (allMass <= 0 || inArea == 0) return 0;
  return (inMass / allMass) / (double(inArea) / double(nx * ny));
}

std::vector<double> cycleClosureMm(const std::vector<std::size_t>& starts, std::size_t from, const PhaseFields& fields, const CineGeometry& g) {
  const std::size_t nx = g.size[0], ny = g.size[1], nt = g.size[3];
  std::vector<Point3> pts;
  for (std::size_t i : starts) pts.push_back({double(i % nx), double((i / nx) % ny), double(i / (nx * ny))});
  std::vector<Point3> end = pts;
  for (std::size_t k = 0; k < nt; ++k)
    for (auto& p : end) {
      const auto u = sampleField(fields[(from + k) % nt], g, p);
      for (int d = 0; d < 3; ++d) p[size_t(d)] += double(u[size_t(d)]) / g.spacingMm[size_t(d)];
    }
  std::vector<double> out(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    double s = 0;
    for (int d = 0; d < 3; ++d) s += std::pow((end[i][size_t(d)] - pts[i][size_t(d)]) * g.spacingMm[size_t(d)], 2);
    out[i] = std::sqrt(s);
  }
  return out;
}

std::vector<std::size_t> myocardiumVoxels(const ContouredStudy& s) {
  const auto& g = s.cine.geometry();
  std::vector<std::size_t> out;
  for (const auto& c : s.slices) {
    if (c.outer.empty()) continue;
    const Polygon& endo = c.outerPhase == c.esPhase ? c.esInner : c.edInner;
    for (std::size_t y = 0; y < g.size[1]; ++y)
      for (std::size_t x = 0; x < g.size[0]; ++x)
        if (insidePolygon(c.outer, double(x), double(y)) && !insidePolygon(endo, double(x), double(y)))
          out.push_back((c.slice * g.size[1] + y) * g.size[0] + x);
  }
  return out;
}

std::vector<std::uint8_t> epicardiumLabels(const ContouredStudy& s, std::size_t phase) {
  const auto& g = s.cine.geometry();
  std::vector<std::uint8_t> lab(g.voxelsPerPhase(), 0);
  for (const auto& c : s.slices) {
    if (c.outer.empty() || c.outerPhase != phase) continue;
    for (std::size_t y = 0; y < g.size[1]; ++y)
      for (std::size_t x = 0; x < g.size[0]; ++x)
        if (insidePolygon(c.outer, double(x), double(y))) lab[(c.slice * g.size[1] + y) * g.size[0] + x] = 1;
  }
  return lab;
}

} // namespace motiontf::bench
