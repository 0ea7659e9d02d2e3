#include "HeartModel.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace motiontf::phantom {
namespace {

constexpr double kEdgeHalfWidthMm = 0.75;  // anti-aliased tissue boundaries: piecewise smooth, not stair-cased
constexpr double kTaperMm = 15.0;
constexpr double kDistractorMarginMm = 12.0;  // beyond the taper and any breathing drift (<= 10 mm)

double smoothstep01(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3 - 2 * t);
}
// 1 inside (d < 0), 0 outside, smooth over +-kEdgeHalfWidthMm.
double soft(double d) { return smoothstep01(0.5 - d / (2 * kEdgeHalfWidthMm)); }

// Approximate signed distance to the ellipsoid (r/R)^2 + (h/L)^2 = 1 (first
// order: (q - 1) / |grad q|), exact on the surface, good near it.
double ellipsoidDistance(double r, double h, double R, double L) {
  const double q = std::sqrt((r / R) * (r / R) + (h / L) * (h / L));
  if (q < 1e-9) return -std::min(R, L);
  const double g = std::sqrt((r / (R * R)) * (r / (R * R)) + (h / (L * L)) * (h / (L * L))) / q;
  return (q - 1) / g;
}

double boxDistance(const Vec3& p, const Vec3& lo, const Vec3& hi) {
  double d = -1e30;
  for (int k = 0; k < 3; ++k) d = std::max({d, lo[size_t(k)] - p[size_t(k)], p[size_t(k)] - hi[size_t(k)]});
  return d;
}

} // namespace

HeartModel::HeartModel(const Scene& scene, const Vec3& lvCentreMm) : scene_(scene), c_(lvCentreMm) {
  const auto& lv = scene.leftVentricle;
  Re_ = lv.endocardialRadiusMm;
  Le_ = lv.endocardialHalfLengthMm;
  T_ = lv.wallThicknessMm;
  hBase_ = lv.baseAboveCentreMm;
  hApex_ = -(Le_ + T_);
  ef_ = lv.ejectionFraction;
  ls_ = lv.longitudinalShortening;
  twistRad_ = lv.twistDeg * std::numbers::pi / 180.0;
  rv_ = scene.rightVentricle.has_value();
  heartRadius_ = Re_ + T_ + 2.0;
  if (rv_) {
    // The RV sits anterior and to the patient's right of the LV (LPS: -x, -y),
    // overlapping it: RV blood is the part of its ellipsoid outside the LV wall.
    rvRadius_ = scene.rightVentricle->radiusMm;
    rvWall_ = scene.rightVentricle->wallThicknessMm;
    const double dist = Re_ + T_ + 0.35 * rvRadius_;
    rvCentreX_ = -0.6 * dist;
    rvCentreY_ = -0.8 * dist;
    heartRadius_ = std::max(heartRadius_, dist + rvRadius_ + rvWall_ + 2.0);
  }
  taper_ = kTaperMm;
  // Bounds on |phi(X) - X|: cavity shrinkage, base descent, twist arc.
  maxDisplacement_ = Re_ * (1 - alpha(1.0)) + ls_ * (hBase_ - hApex_) + std::abs(twistRad_) * heartRadius_ + 2.0;
}

bool HeartModel::mayShowHeart(const Vec3& x, double marginMm) const {
  const double dx = x[0] - c_[0], dy = x[1] - c_[1], h = x[2] - c_[2];
  const double reach = heartRadius_ + maxDisplacement_ + marginMm + 2 * kEdgeHalfWidthMm;
  const double along = maxDisplacement_ + marginMm + 2 * kEdgeHalfWidthMm;
  return dx * dx + dy * dy < reach * reach && h < hBase_ + along && h > hApex_ - along;
}

double HeartModel::alpha(double c) const { return std::sqrt((1 - ef_ * c) / (1 - ls_ * c)); }

double HeartModel::weight(double r, double h) const {
  const double wr = 1 - smoothstep01((r - heartRadius_) / taper_);
  const double wh = 1 - smoothstep01((h - hBase_) / taper_) - smoothstep01((hApex_ - h) / taper_);
  return std::max(0.0, wr * std::max(0.0, wh));
}

bool HeartModel::inMovingDomain(const Vec3& x, double marginMm) const {
  const double dx = x[0] - c_[0], dy = x[1] - c_[1], h = x[2] - c_[2];
  const double reach = heartRadius_ + taper_ + marginMm + 1.0;
  return dx * dx + dy * dy < reach * reach && h < hBase_ + taper_ + marginMm + 1.0 && h > hApex_ - taper_ - marginMm - 1.0;
}

Vec3 HeartModel::forward(const Vec3& X, double c, const Vec3& drift) const {
  const double px = X[0] - c_[0], py = X[1] - c_[1], h = X[2] - c_[2];
  const double r = std::sqrt(px * px + py * py);  // not std::hypot: this is the hot loop
  const double w = weight(r, h);
  if (w == 0.0) return X;
  // radial
  const double hc = std::min(h, hBase_);
  const double rho = std::abs(hc) < Le_ ? Re_ * std::sqrt(1 - (hc / Le_) * (hc / Le_)) : 0.0;
  const double a = alpha(c);
  const double rIn = r < rho ? a * r : std::sqrt(r * r + rho * rho * (a * a - 1));
  const double rNew = r + w * (rIn - r);
  const double scale = r > 1e-12 ? rNew / r : 1 + w * (a - 1);
  double qx = px * scale, qy = py * scale;
  // twist, growing from apex to base
  const double frac = std::clamp((h - hApex_) / (hBase_ - hApex_), 0.0, 1.0);
  const double g = w * twistRad_ * c * frac;
  if (g != 0.0) {
    const double cg = std::cos(g), sg = std::sin(g);
    const double tx = cg * qx - sg * qy;
    qy = sg * qx + cg * qy;
    qx = tx;
  }
  // longitudinal shortening toward the fixed apex
  const double hNew = h - w * ls_ * c * std::max(0.0, h - hApex_);
  return {c_[0] + qx + w * drift[0], c_[1] + qy + w * drift[1], c_[2] + hNew + w * drift[2]};
}

Vec3 HeartModel::inverse(const Vec3& x, double c, const Vec3& drift, double* radialStrain, const Vec3* guess) const {
  Vec3 X = x;
  if (guess) X = {x[0] + (*guess)[0], x[1] + (*guess)[1], x[2] + (*guess)[2]};
  for (int it = 0; it < 60; ++it) {
    const Vec3 y = forward(X, c, drift);
    const double ex = y[0] - x[0], ey = y[1] - x[1], ez = y[2] - x[2];
    X[0] -= ex;
    X[1] -= ey;
    X[2] -= ez;
    if (ex * ex + ey * ey + ez * ez < 1e-12) break;  // 1e-6 mm
  }
  if (radialStrain) {
    *radialStrain = 0;
    const double px = X[0] - c_[0], py = X[1] - c_[1], h = X[2] - c_[2];
    const double r = std::hypot(px, py);
    const double hc = std::min(h, hBase_);
    const double rho = std::abs(hc) < Le_ ? Re_ * std::sqrt(1 - (hc / Le_) * (hc / Le_)) : 0.0;
    if (r >= rho && r > 1e-9) {
      const double a = alpha(c);
      const double w = weight(r, h);
      const double rNew = r + w * (std::sqrt(r * r + rho * rho * (a * a - 1)) - r);
      // Thickness stretch of a thin ring under the area-preserving map: dr'/dr = r / r'.
      *radialStrain = r / rNew - 1;
    }
  }
  return X;
}

AnatomySample HeartModel::heart(const Vec3& X) const {
  const auto& lv = scene_.leftVentricle;
  const double px = X[0] - c_[0], py = X[1] - c_[1], h = X[2] - c_[2];
  const double r = std::hypot(px, py);
  const double dBase = h - hBase_;
  const double dEndo = std::max(ellipsoidDistance(r, h, Re_, Le_), dBase);
  const double dEpiRaw = ellipsoidDistance(r, h, Re_ + T_, Le_ + T_);
  const double dEpi = std::max(dEpiRaw, dBase);
  const double mCav = soft(dEndo), mWall = soft(dEpi);
  AnatomySample s;
  s.myocardiumWeight = std::max(0.0, mWall - mCav);
  s.intensity = lv.bloodIntensity * mCav + lv.myocardiumIntensity * s.myocardiumWeight;
  s.label = dEndo < 0 ? BloodPool : dEpi < 0 ? Myocardium : Background;
  if (rv_) {
    const auto& rv = *scene_.rightVentricle;
    const double rr = std::hypot(px - rvCentreX_, py - rvCentreY_);
    const double Lrv = 0.85 * (Le_ + T_);
    const double dRvCav = std::max({ellipsoidDistance(rr, h, rvRadius_, Lrv), -dEpiRaw, dBase});
    const double dRvWall = std::max({ellipsoidDistance(rr, h, rvRadius_ + rvWall_, Lrv + rvWall_), -dEpiRaw, dBase});
    const double mRvCav = soft(dRvCav), mRvWall = std::max(0.0, soft(dRvWall) - mRvCav);
    s.intensity += rv.bloodIntensity * mRvCav + rv.myocardiumIntensity * mRvWall;
    s.myocardiumWeight += mRvWall;
    if (s.label == Background) s.label = dRvCav < 0 ? BloodPool : dRvWall < 0 ? Myocardium : Background;
  }
  s.myocardium = s.myocardiumWeight > 0;
  return s;
}

AnatomySample HeartModel::distractors(const Vec3& x) const {
  AnatomySample s;
  if (scene_.distractors.empty()) return s;
  const double D = heartRadius_ + taper_ + kDistractorMarginMm;
  const double px = x[0] - c_[0], py = x[1] - c_[1], pz = x[2] - c_[2];
  for (const auto& d : scene_.distractors) {
    double dist;
    if (d.kind == "chestWall") {
      // Anterior (-y in LPS) slab across the chest.
      dist = boxDistance({px, py, pz}, {-(D + 80), -(D + 16), -1e4}, {D + 80, -D, 1e4});
    } else if (d.kind == "liver") {
      // To the patient's right (-x), inferior-leaning; bright like myocardium in SSFP.
      dist = ellipsoidDistance(std::hypot((px + D + 48) / 48 * 60, (py - 10) / 62 * 60), pz + 20, 60, 75);
    } else {  // spine: posterior (+y) vertical cylinder
      dist = std::hypot(px - 10, py - (D + 20)) - 16;
    }
    const double m = soft(dist);
    if (m > 0) s.intensity = std::max(s.intensity, d.intensity * m);
    if (dist < 0) s.label = StaticTissue;
  }
  return s;
}

double HeartModel::cavityVolumeMm3(double c) const {
  auto F = [&](double h) { return h - h * h * h / (3 * Le_ * Le_); };
  const double v0 = std::numbers::pi * Re_ * Re_ * (F(std::min(hBase_, Le_)) - F(-Le_));
  return v0 * (1 - ef_ * c);
}

} // namespace motiontf::phantom
