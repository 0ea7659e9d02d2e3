// What both ray casters share: settings and input checks, cameras, the
// frame's matrices and the empty-space block table, PSNR.
#include "RayCaster.h"

#include "RaySetup.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace motiontf::render {

void RenderSettings::validate() const {
  auto bad = [](const std::string& w) { throw std::invalid_argument("render setting " + w); };
  if (!(stepFraction >= 0.01 && stepFraction <= 4)) bad("stepFraction must be in [0.01, 4]");
  if (!(opacityUnitMm > 0 && opacityUnitMm < 1e4)) bad("opacityUnitMm must be positive");
  if (!(earlyTermination > 0 && earlyTermination <= 1)) bad("earlyTermination must be in (0, 1]");
}

namespace detail {

void checkGrid(const VolumeGrid& g) {
  for (int d = 0; d < 3; ++d) {
    if (g.size[size_t(d)] < 1) throw std::invalid_argument("the volume is empty (a size of 0 along an axis)");
    if (!(g.spacingMm[size_t(d)] > 0 && std::isfinite(g.spacingMm[size_t(d)]))) throw std::invalid_argument("the volume's spacing must be positive and finite");
  }
}

void checkDesign(const tf::TfDesign& design, const RenderSettings& s, unsigned available) {
  if (design.opacity.isColour()) throw std::invalid_argument("the design '" + design.name + "' has a colour (lut) as its opacity; opacity must be a number");
  const unsigned need = design.attributes() | (s.shading ? unsigned(tf::UsesI) : 0u);
  for (int a = 0; a < int(kAttributeCount); ++a)
    if ((need & (1u << a)) && !(available & (1u << a))) {
      if (kMotionAttributes & (1u << a))
        throw std::invalid_argument("the design '" + design.name + "' reads " + attributeName(Attribute(a)) +
                                    ", but no motion was computed for this study; compute the flow first");
      throw std::invalid_argument(std::string("the design '") + design.name + "' reads " + attributeName(Attribute(a)) + ", which was not supplied");
    }
}

void checkVolumes(const RenderInputs& in, unsigned uses) {
  checkGrid(in.grid);
  const std::size_t n = in.grid.count();
  for (int a = 0; a < int(kAttributeCount); ++a)
    if ((uses & (1u << a)) && in.attributes[size_t(a)].size() != n)
      throw std::invalid_argument(std::string("attribute ") + attributeName(Attribute(a)) + " has " + std::to_string(in.attributes[size_t(a)].size()) + " values for " +
                                  std::to_string(n) + " voxels");
  if (!in.displacementMm.empty() && in.displacementMm.size() != 3 * n)
    throw std::invalid_argument("the displacement field has " + std::to_string(in.displacementMm.size()) + " values for " + std::to_string(n) + " voxels");
  if (!in.labels.empty() && in.labels.size() != n)
    throw std::invalid_argument("the label volume has " + std::to_string(in.labels.size()) + " values for " + std::to_string(n) + " voxels");
}

} // namespace detail

void checkInputs(const tf::TfDesign& design, const RenderInputs& in, const Camera& cam, const RenderSettings& s) {
  s.validate();
  detail::checkGrid(in.grid);
  if (cam.width < 1 || cam.height < 1 || cam.width > 16384 || cam.height > 16384)
    throw std::invalid_argument("the output must be 1 to 16384 pixels per side, got " + std::to_string(cam.width) + " x " + std::to_string(cam.height));
  unsigned present = 0;
  for (int a = 0; a < int(kAttributeCount); ++a)
    if (!in.attributes[size_t(a)].empty()) present |= 1u << a;
  detail::checkDesign(design, s, present);
  detail::checkVolumes(in, design.attributes() | (s.shading ? unsigned(tf::UsesI) : 0u));
}

namespace {

std::array<double, 3> centreOf(const VolumeGrid& g, double& radius) {
  std::array<double, 3> c{};
  double half[3];
  for (int d = 0; d < 3; ++d) half[d] = 0.5 * double(g.size[size_t(d)] > 1 ? g.size[size_t(d)] - 1 : 1) * g.spacingMm[size_t(d)];
  for (int r = 0; r < 3; ++r) {
    c[size_t(r)] = g.originMm[size_t(r)];
    for (int d = 0; d < 3; ++d) c[size_t(r)] += g.direction[size_t(3 * r + d)] * (g.size[size_t(d)] > 1 ? half[d] : 0.0);
  }
  radius = std::sqrt(half[0] * half[0] + half[1] * half[1] + half[2] * half[2]);
  return c;
}

} // namespace

Camera resizedCamera(const Camera& cam, int width, int height) {
  Camera c = cam;
  c.width = width, c.height = height;
  // OpenGL projections scale x by (y scale) / aspect: only that term changes.
  c.projection[0] = cam.projection[5] * double(height) / double(std::max(width, 1));
  return c;
}

std::array<double, 3> gridCentre(const VolumeGrid& g) {
  double r = 0;
  return centreOf(g, r);
}

double pixelsPerMm(const Camera& cam, const std::array<double, 3>& c) {
  const auto PV = detail::multiply(cam.projection, cam.view);
  // The camera's right axis in world space is the view matrix's first row.
  const double q[3] = {c[0] + cam.view[0], c[1] + cam.view[1], c[2] + cam.view[2]};
  auto px = [&](const double* p, double& x, double& y) {
    double v[4];
    for (int i = 0; i < 4; ++i) v[i] = PV[size_t(4 * i)] * p[0] + PV[size_t(4 * i + 1)] * p[1] + PV[size_t(4 * i + 2)] * p[2] + PV[size_t(4 * i + 3)];
    if (!(v[3] > 0)) return false;
    x = v[0] / v[3] * 0.5 * cam.width, y = v[1] / v[3] * 0.5 * cam.height;
    return true;
  };
  double ax, ay, bx, by;
  if (!px(c.data(), ax, ay) || !px(q, bx, by)) return std::nan("");
  return std::hypot(bx - ax, by - ay);
}

Camera orbitCamera(const VolumeGrid& grid, int width, int height, double azimuthDeg, double elevationDeg, bool perspective) {
  double R = 1;
  const auto c = centreOf(grid, R);
  R = std::max(R, 1e-3);
  const double az = azimuthDeg * M_PI / 180, el = elevationDeg * M_PI / 180;
  const double dir[3] = {std::cos(el) * std::sin(az), -std::cos(el) * std::cos(az), std::sin(el)};  // from centre to eye
  // Camera axes: forward f = -dir, right s, up u (world z unless nearly parallel).
  double up[3] = {0, 0, 1};
  if (std::abs(dir[2]) > 0.99) up[0] = 0, up[1] = 1, up[2] = 0;
  const double f[3] = {-dir[0], -dir[1], -dir[2]};
  double s[3] = {f[1] * up[2] - f[2] * up[1], f[2] * up[0] - f[0] * up[2], f[0] * up[1] - f[1] * up[0]};
  const double sl = std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
  for (double& v : s) v /= sl;
  const double u[3] = {s[1] * f[2] - s[2] * f[1], s[2] * f[0] - s[0] * f[2], s[0] * f[1] - s[1] * f[0]};
  const double aspect = double(width) / double(std::max(height, 1));
  const double fovy = 30 * M_PI / 180, ty = std::tan(fovy / 2), tx = ty * aspect;
  // Fit the grid's 8 corners (not its bounding sphere: CMR stacks are flat).
  double dist = 0, halfH = 0, depth = 0;
  for (int k = 0; k < 8; ++k) {
    double p[3];
    for (int r = 0; r < 3; ++r) {
      p[r] = grid.originMm[size_t(r)] - c[size_t(r)];
      for (int d = 0; d < 3; ++d) {
        const double ext = grid.size[size_t(d)] > 1 ? double(grid.size[size_t(d)] - 1) * grid.spacingMm[size_t(d)] : 0.0;
        p[r] += grid.direction[size_t(3 * r + d)] * (((k >> d) & 1) ? ext : 0.0);
      }
    }
    const double xc = p[0] * s[0] + p[1] * s[1] + p[2] * s[2], yc = p[0] * u[0] + p[1] * u[1] + p[2] * u[2];
    const double zc = p[0] * dir[0] + p[1] * dir[1] + p[2] * dir[2];  // towards the eye
    dist = std::max({dist, zc + std::abs(xc) / tx, zc + std::abs(yc) / ty});
    halfH = std::max({halfH, std::abs(yc), std::abs(xc) / aspect});
    depth = std::max(depth, std::abs(zc));
  }
  dist = perspective ? std::max(1.08 * dist, 1.5 * R) : 3 * R;
  halfH = std::max(1.05 * halfH, 1e-3);
  const double eye[3] = {c[0] + dist * dir[0], c[1] + dist * dir[1], c[2] + dist * dir[2]};
  Camera cam;
  cam.width = width, cam.height = height;
  cam.view = {s[0], s[1], s[2], -(s[0] * eye[0] + s[1] * eye[1] + s[2] * eye[2]),
              u[0], u[1], u[2], -(u[0] * eye[0] + u[1] * eye[1] + u[2] * eye[2]),
              -f[0], -f[1], -f[2], (f[0] * eye[0] + f[1] * eye[1] + f[2] * eye[2]),
              0, 0, 0, 1};
  const double nearP = std::max(dist - 1.1 * std::max(depth, 1e-3), 0.01 * dist), farP = dist + 1.1 * std::max(depth, 1e-3) + 1;
  if (perspective) {
    const double t = 1 / ty;
    cam.projection = {t / aspect, 0, 0, 0, 0, t, 0, 0, 0, 0, (farP + nearP) / (nearP - farP), 2 * farP * nearP / (nearP - farP), 0, 0, -1, 0};
  } else {
    cam.projection = {1 / (aspect * halfH), 0, 0, 0, 0, 1 / halfH, 0, 0, 0, 0, -2 / (farP - nearP), -(farP + nearP) / (farP - nearP), 0, 0, 0, 1};
  }
  return cam;
}

double psnrRgb(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() != b.size() || a.size() % 4) throw std::invalid_argument("psnrRgb: buffers differ in size");
  double se = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < a.size(); i += 4)
    for (int c = 0; c < 3; ++c) {
      if (!std::isfinite(a[i + size_t(c)]) || !std::isfinite(b[i + size_t(c)])) return 0;
      const double d = double(std::clamp(a[i + size_t(c)], 0.0f, 1.0f)) - double(std::clamp(b[i + size_t(c)], 0.0f, 1.0f));
      se += d * d, ++n;
    }
  if (n == 0 || se == 0) return 99;
  return std::min(99.0, 10 * std::log10(double(n) / se));
}

namespace detail {

std::array<double, 16> multiply(const std::array<double, 16>& a, const std::array<double, 16>& b) {
  std::array<double, 16> r{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) r[size_t(4 * i + j)] += a[size_t(4 * i + k)] * b[size_t(4 * k + j)];
  return r;
}

std::array<double, 16> inverse(const std::array<double, 16>& m) {
  // Gauss-Jordan with partial pivoting.
  double a[4][8];
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 8; ++j) a[i][j] = j < 4 ? m[size_t(4 * i + j)] : (j - 4 == i ? 1.0 : 0.0);
  for (int c = 0; c < 4; ++c) {
    int p = c;
    for (int r = c + 1; r < 4; ++r)
      if (std::abs(a[r][c]) > std::abs(a[p][c])) p = r;
    if (!(std::abs(a[p][c]) > 1e-300)) throw std::invalid_argument("the camera's view-projection matrix is singular");
    if (p != c)
      for (int j = 0; j < 8; ++j) std::swap(a[p][j], a[c][j]);
    const double inv = 1 / a[c][c];
    for (int j = 0; j < 8; ++j) a[c][j] *= inv;
    for (int r = 0; r < 4; ++r) {
      if (r == c) continue;
      const double k = a[r][c];
      for (int j = 0; j < 8; ++j) a[r][j] -= k * a[c][j];
    }
  }
  std::array<double, 16> r{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) r[size_t(4 * i + j)] = a[i][j + 4];
  return r;
}

std::vector<float> tileRanges(const RaySetup& r, int width, int height) {
  const int tx = (width + kTileSide - 1) / kTileSide, ty = (height + kTileSide - 1) / kTileSide;
  std::vector<float> out(2 * std::size_t(tx) * std::size_t(ty));
  auto fill = [&](float lo, float hi) {
    for (std::size_t i = 0; i < out.size(); i += 2) out[i] = lo, out[i + 1] = hi;
  };
  if (!r.anyOccupied) {
    fill(1, 0);
    return out;
  }
  // A ray's points are near + t (far - near), near and far the pixel's
  // points on the two planes: in clip space (1 - t) a (x, y, -1, 1) + t b
  // (x, y, 1, 1), with a, b the reciprocals of the w of the inverse
  // projection there. So a point with clip coordinates C lies at
  // t = (C_z + C_w) / (2 b) on the ray through it, whichever side of the eye
  // it is. Where a and b do not depend on the pixel (any affine view under
  // a perspective or parallel projection: the inverse's last row is
  // (0, 0, ., .)), t is affine in the point, and over a block it ranges
  // between its corners' values on every ray through it.
  const auto& M = r.invPV;
  const double wScale = std::abs(M[14]) + std::abs(M[15]);
  const double a = 1 / (M[15] - M[14]), b = 1 / (M[15] + M[14]);
  if (!(wScale > 0) || std::abs(M[12]) > 1e-9 * wScale || std::abs(M[13]) > 1e-9 * wScale || !std::isfinite(a) || !std::isfinite(b)) {
    fill(0, 1);
    return out;
  }
  // The kernel builds its rays from these matrices in float: a and b are
  // differences of nearly equal terms when the far plane is much further
  // than the near one, and its t is off by a few float steps times far /
  // near. The interval is widened by that, and by two samples in the
  // kernel.
  const double margin = 1e-6 + 1e-6 * std::max(std::abs(a / b), std::abs(b / a));
  std::array<double, 16> toIndex{};
  for (int i = 0; i < 12; ++i) toIndex[size_t(i)] = r.worldToIndex[size_t(i)];
  toIndex[15] = 1;
  const std::array<double, 16> clipOfIndex = multiply(r.PV, inverse(toIndex));
  fill(1, 0);
  for (int bz = 0; bz < r.blocks[2]; ++bz)
    for (int by = 0; by < r.blocks[1]; ++by)
      for (int bx = 0; bx < r.blocks[0]; ++bx) {
        if (!r.occupied[size_t((bz * r.blocks[1] + by) * r.blocks[0] + bx)]) continue;
        // The block's samples: those whose clamped voxel index shifts to it
        // (the first and last blocks reach the sampled box's faces), a
        // thousandth of a voxel wider.
        const int bi[3] = {bx, by, bz};
        double lo[3], hi[3];
        for (int d = 0; d < 3; ++d) {
          lo[d] = (bi[d] == 0 ? r.boxLo[size_t(d)] : double(bi[d] * kBlock[size_t(d)])) - 1e-3;
          hi[d] = (bi[d] == r.blocks[size_t(d)] - 1 ? r.boxHi[size_t(d)] : double((bi[d] + 1) * kBlock[size_t(d)])) + 1e-3;
        }
        double q[8][4], t0 = 1e300, t1 = -1e300;
        bool projects = true;
        for (int c = 0; c < 8; ++c) {
          const double p[4] = {c & 1 ? hi[0] : lo[0], c & 2 ? hi[1] : lo[1], c & 4 ? hi[2] : lo[2], 1};
          for (int i = 0; i < 4; ++i) {
            q[c][i] = 0;
            for (int j = 0; j < 4; ++j) q[c][i] += clipOfIndex[size_t(4 * i + j)] * p[j];
          }
          const double t = (q[c][2] + q[c][3]) / (2 * b);
          t0 = std::min(t0, t), t1 = std::max(t1, t);
          projects = projects && q[c][3] > 1e-12;
        }
        t0 -= margin, t1 += margin;
        if (!(t1 >= 0 && t0 <= 1)) continue;  // wholly before the near plane (or behind the eye) or past the far one
        if (!projects) {  // it reaches the eye's plane: no rectangle on the screen bounds it
          fill(0, 1);
          return out;
        }
        double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
        for (const auto& c : q) {
          const double px = (c[0] / c[3] + 1) * 0.5 * width - 0.5, py = (c[1] / c[3] + 1) * 0.5 * height - 0.5;
          x0 = std::min(x0, px), x1 = std::max(x1, px), y0 = std::min(y0, py), y1 = std::max(y1, py);
        }
        // Clamped before the conversion: a corner near the eye's plane projects far off the screen.
        auto pixel = [](double v, int n) { return int(std::clamp(v, -2.0, double(n) + 1)); };
        const int ix0 = std::max(0, pixel(std::floor(x0), width) - 1), ix1 = std::min(width - 1, pixel(std::ceil(x1), width) + 1);
        const int iy0 = std::max(0, pixel(std::floor(y0), height) - 1), iy1 = std::min(height - 1, pixel(std::ceil(y1), height) + 1);
        if (ix0 > ix1 || iy0 > iy1) continue;
        const float lo_t = float(std::max(0.0, t0)), hi_t = float(std::min(1.0, t1));
        for (int y = iy0 / kTileSide; y <= iy1 / kTileSide; ++y)
          for (int x = ix0 / kTileSide; x <= ix1 / kTileSide; ++x) {
            float* e = &out[2 * (std::size_t(y) * std::size_t(tx) + std::size_t(x))];
            e[0] = std::min(e[0], lo_t), e[1] = std::max(e[1], hi_t);
          }
      }
  return out;
}

RaySetup makeRaySetup(const tf::TfDesign& design, const RenderInputs& in, const Camera& cam, const RenderSettings& s) {
  RaySetup r;
  setupCamera(r, cam);
  setupVolume(r, design, in, s);
  return r;
}

void setupCamera(RaySetup& r, const Camera& cam) {
  r.PV = multiply(cam.projection, cam.view);
  r.invPV = inverse(r.PV);
}

std::vector<float> colourTable(const tf::ColourMap& map) {
  std::vector<float> t(4 * std::size_t(kColourTable + 1), 0.0f);
  for (int i = 0; i <= kColourTable; ++i) {
    const auto c = map.at(double(i) / kColourTable);
    for (int k = 0; k < 3; ++k) t[4 * std::size_t(i) + std::size_t(k)] = float(c[std::size_t(k)]);
  }
  return t;
}

std::vector<float> opacityCorrectionTable(double exponent) {
  std::vector<float> t(std::size_t(kCorrectionTable) + 1);
  for (int i = 0; i <= kCorrectionTable; ++i) t[std::size_t(i)] = float(1 - std::pow(1 - double(i) / kCorrectionTable, exponent));
  return t;
}

std::vector<std::uint8_t> emptyRadii(const std::vector<std::uint8_t>& occupied, const std::array<int, 3>& n) {
  // The chessboard (L-infinity) distance to the nearest occupied block, in two
  // raster passes over the 26-neighbourhood (exact for this metric); blocks
  // outside the grid count as empty. The empty cube around a block at
  // distance D has radius D - 1, stored as D.
  const int cap = 255;
  std::vector<int> dist(occupied.size());
  for (std::size_t b = 0; b < occupied.size(); ++b) dist[b] = occupied[b] ? 0 : cap;
  auto at = [&](int x, int y, int z) -> int& { return dist[std::size_t((z * n[1] + y) * n[0] + x)]; };
  auto pass = [&](int sign) {
    const int z0 = sign > 0 ? 0 : n[2] - 1, y0 = sign > 0 ? 0 : n[1] - 1, x0 = sign > 0 ? 0 : n[0] - 1;
    for (int z = z0; z >= 0 && z < n[2]; z += sign)
      for (int y = y0; y >= 0 && y < n[1]; y += sign)
        for (int x = x0; x >= 0 && x < n[0]; x += sign) {
          int& d = at(x, y, z);
          for (int dz = -1; dz <= 1; ++dz)
            for (int dy = -1; dy <= 1; ++dy)
              for (int dx = -1; dx <= 1; ++dx) {
                // Neighbours already visited in this pass's raster order.
                const int order = (dz * 3 + dy) * 3 + dx;
                if (order * sign >= 0) continue;
                const int qx = x + dx, qy = y + dy, qz = z + dz;
                if (qx < 0 || qy < 0 || qz < 0 || qx >= n[0] || qy >= n[1] || qz >= n[2]) continue;
                d = std::min(d, at(qx, qy, qz) + 1);
              }
        }
  };
  pass(1);
  pass(-1);
  std::vector<std::uint8_t> r(occupied.size());
  for (std::size_t b = 0; b < r.size(); ++b) r[b] = std::uint8_t(std::min(dist[b], cap));
  return r;
}

namespace {

// Every block occupied: nothing skipped.
void markAllOccupied(RaySetup& r) {
  const std::size_t nb = std::size_t(r.blocks[0]) * size_t(r.blocks[1]) * size_t(r.blocks[2]);
  r.occupied.assign(nb, 1);
  r.emptyRadius.assign(nb, 0);
  r.anyOccupied = true;
  r.occupiedLo = r.boxLo, r.occupiedHi = r.boxHi;
}

} // namespace

void setupVolume(RaySetup& r, const tf::TfDesign& design, const RenderInputs& in, const RenderSettings& s) {
  setupGrid(r, in.grid, s);
  if (!s.emptySpaceSkipping) return;
  classifyBlocks(r, design, blockRanges(in, design.opacity.attributes(), r.blocks), s);
}

void setupGrid(RaySetup& r, const VolumeGrid& g, const RenderSettings& s) {
  for (int d = 0; d < 3; ++d) {
    double off = 0;
    for (int k = 0; k < 3; ++k) {
      r.worldToIndex[size_t(4 * d + k)] = g.direction[size_t(3 * k + d)] / g.spacingMm[size_t(d)];
      off += g.direction[size_t(3 * k + d)] * g.originMm[size_t(k)];
    }
    r.worldToIndex[size_t(4 * d + 3)] = -off / g.spacingMm[size_t(d)];
    const bool thin = g.size[size_t(d)] == 1;  // one slice: sample a slab one voxel thick
    r.boxLo[size_t(d)] = thin ? -0.5 : 0.0;
    r.boxHi[size_t(d)] = thin ? 0.5 : double(g.size[size_t(d)] - 1);
  }
  r.stepMm = s.stepFraction * std::min({g.spacingMm[0], g.spacingMm[1], g.spacingMm[2]});
  r.blocks = blockCounts(g);
  markAllOccupied(r);
}

std::array<int, 3> blockCounts(const VolumeGrid& g) {
  std::array<int, 3> b{};
  for (int d = 0; d < 3; ++d) b[size_t(d)] = int((g.size[size_t(d)] + size_t(kBlock[size_t(d)]) - 1) / size_t(kBlock[size_t(d)]));
  return b;
}

BlockRanges blockRanges(const RenderInputs& in, unsigned uses, const std::array<int, 3>& blocks) {
  // Per block, the range of every attribute in `uses` over the voxels its
  // samples interpolate from (trilinear values stay within the corners).
  const auto& g = in.grid;
  BlockRanges ranges(std::size_t(blocks[0]) * size_t(blocks[1]) * size_t(blocks[2]));
  for (auto& b : ranges)
    for (auto& iv : b) iv = {1e30, -1e30};
  const auto& sz = g.size;
  for (int a = 0; a < int(kAttributeCount); ++a) {
    if (!(uses & (1u << a))) continue;
    const float* v = in.attributes[size_t(a)].data();
    for (std::size_t z = 0; z < sz[2]; ++z)
      for (std::size_t y = 0; y < sz[1]; ++y) {
        // A voxel feeds the block it is in and, on a block's lower face, the block before it.
        const std::size_t by0 = y / size_t(kBlock[1]), bz0 = z / size_t(kBlock[2]);
        const std::size_t by1 = (y % size_t(kBlock[1]) == 0 && y > 0) ? by0 - 1 : by0;
        const std::size_t bz1 = (z % size_t(kBlock[2]) == 0 && z > 0) ? bz0 - 1 : bz0;
        const float* row = v + (z * sz[1] + y) * sz[0];
        for (std::size_t bx = 0; bx < size_t(blocks[0]); ++bx) {
          // The block's own voxels plus the first voxel of the next block.
          const std::size_t x0 = bx * size_t(kBlock[0]), x1 = std::min(sz[0] - 1, x0 + size_t(kBlock[0]));
          double lo = row[x0], hi = row[x0];
          for (std::size_t x = x0 + 1; x <= x1; ++x) lo = std::min(lo, double(row[x])), hi = std::max(hi, double(row[x]));
          for (std::size_t bz = bz1; bz <= bz0; ++bz)
            for (std::size_t by = by1; by <= by0; ++by) {
              auto& iv = ranges[(bz * size_t(blocks[1]) + by) * size_t(blocks[0]) + bx][size_t(a)];
              iv.lo = std::min(iv.lo, lo), iv.hi = std::max(iv.hi, hi);
            }
        }
      }
  }
  return ranges;
}

std::vector<std::uint8_t> blockMotion(const RenderInputs& in, const std::array<int, 3>& blocks) {
  std::vector<std::uint8_t> moves(std::size_t(blocks[0]) * size_t(blocks[1]) * size_t(blocks[2]), 0);
  if (in.displacementMm.empty()) return moves;
  // 1 where a voxel moves, ranged over the voxels each block's samples read as blockRanges ranges an attribute.
  std::vector<float> moving(in.grid.count(), 0.0f);
  const float* d = in.displacementMm.data();
  for (std::size_t i = 0; i < moving.size(); ++i)
    for (int c = 0; c < 3; ++c)
      if (std::isfinite(d[3 * i + size_t(c)]) && d[3 * i + size_t(c)] != 0.0f) moving[i] = 1.0f;
  RenderInputs mask;
  mask.grid = in.grid;
  mask.attributes[0] = moving;
  const BlockRanges r = blockRanges(mask, tf::UsesI, blocks);
  for (std::size_t b = 0; b < moves.size(); ++b) moves[b] = r[b][0].hi > 0 ? 1 : 0;
  return moves;
}

void classifyBlocks(RaySetup& r, const tf::TfDesign& design, const BlockRanges& ranges, const RenderSettings& s) {
  markAllOccupied(r);
  if (!s.emptySpaceSkipping) return;
  const std::size_t nb = r.occupied.size();
  if (ranges.size() != nb) throw std::logic_error("classifyBlocks: the block ranges are for another grid");
  // The opacity interval over a block's attribute ranges bounds every
  // sample's opacity there.
  const unsigned uses = design.opacity.attributes();
  for (std::size_t b = 0; b < nb; ++b) {
    auto iv = ranges[b];
    for (int a = 0; a < int(kAttributeCount); ++a)
      if (!(uses & (1u << a))) iv[size_t(a)] = {0, 0};
      else if (iv[size_t(a)].lo > iv[size_t(a)].hi) throw std::logic_error("classifyBlocks: no range of an attribute the design reads");
    const tf::Interval o = design.opacity.rangeOver(iv);
    r.occupied[b] = design.curve.maxOver(o.lo, o.hi) > 0 ? 1 : 0;
  }
  // The box around every occupied block: a ray marches only where it crosses it.
  int lo[3] = {r.blocks[0], r.blocks[1], r.blocks[2]}, hi[3] = {-1, -1, -1};
  for (int bz = 0; bz < r.blocks[2]; ++bz)
    for (int by = 0; by < r.blocks[1]; ++by)
      for (int bx = 0; bx < r.blocks[0]; ++bx)
        if (r.occupied[size_t((bz * r.blocks[1] + by) * r.blocks[0] + bx)]) {
          const int b[3] = {bx, by, bz};
          for (int d = 0; d < 3; ++d) lo[d] = std::min(lo[d], b[d]), hi[d] = std::max(hi[d], b[d]);
        }
  r.anyOccupied = hi[0] >= 0;
  r.emptyRadius = emptyRadii(r.occupied, r.blocks);
  for (int d = 0; d < 3; ++d) {
    r.occupiedLo[size_t(d)] = std::max(r.boxLo[size_t(d)], double(lo[d] * kBlock[size_t(d)]));
    r.occupiedHi[size_t(d)] = std::min(r.boxHi[size_t(d)], double((hi[d] + 1) * kBlock[size_t(d)]));
  }
}

} // namespace detail
} // namespace motiontf::render
