#include "OpacityCurveEditor.h"

#include <QMouseEvent>
#include <QPainter>
#include <QPainterPath>

#include <algorithm>
#include <cmath>

namespace motiontf::gui {

namespace {
constexpr double kMargin = 8;
constexpr double kPickPx = 7;
} // namespace

OpacityCurveEditor::OpacityCurveEditor(QWidget* parent) : QWidget(parent) {
  setMinimumHeight(110);
  setMouseTracking(false);
}

void OpacityCurveEditor::setCurve(const Points& points) {
  points_ = points;
  update();
}

void OpacityCurveEditor::setHistogram(std::vector<double> bins) {
  histogram_ = std::move(bins);
  update();
}

QPointF OpacityCurveEditor::toWidget(double x, double a) const {
  const double w = width() - 2 * kMargin, h = height() - 2 * kMargin;
  return {kMargin + x * w, kMargin + (1 - a) * h};
}

std::pair<double, double> OpacityCurveEditor::fromWidget(QPointF p) const {
  const double w = std::max(1.0, width() - 2 * kMargin), h = std::max(1.0, height() - 2 * kMargin);
  return {std::clamp((p.x() - kMargin) / w, 0.0, 1.0), std::clamp(1 - (p.y() - kMargin) / h, 0.0, 1.0)};
}

int OpacityCurveEditor::pick(QPointF p) const {
  for (std::size_t i = 0; i < points_.size(); ++i) {
    const QPointF q = toWidget(points_[i].first, points_[i].second);
    if (std::hypot(q.x() - p.x(), q.y() - p.y()) <= kPickPx) return int(i);
  }
  return -1;
}

void OpacityCurveEditor::paintEvent(QPaintEvent*) {
  QPainter p(this);
  p.setRenderHint(QPainter::Antialiasing);
  p.fillRect(rect(), QColor(30, 30, 30));
  if (!histogram_.empty()) {
    double top = 0;
    for (double c : histogram_) top = std::max(top, std::log1p(c));
    const double bw = (width() - 2 * kMargin) / double(histogram_.size());
    for (std::size_t i = 0; i < histogram_.size(); ++i) {
      const double v = top > 0 ? std::log1p(histogram_[i]) / top : 0;
      const QPointF base = toWidget(double(i) / double(histogram_.size()), 0);
      p.fillRect(QRectF(base.x(), base.y() - v * (height() - 2 * kMargin), bw, v * (height() - 2 * kMargin)), QColor(90, 90, 90));
    }
  }
  QPainterPath path;
  for (std::size_t i = 0; i < points_.size(); ++i) {
    const QPointF q = toWidget(points_[i].first, points_[i].second);
    i ? path.lineTo(q) : path.moveTo(q);
  }
  p.setPen(QPen(QColor(240, 200, 60), 2));
  p.drawPath(path);
  p.setBrush(QColor(240, 200, 60));
  for (const auto& pt : points_) p.drawEllipse(toWidget(pt.first, pt.second), 4, 4);
}

void OpacityCurveEditor::mousePressEvent(QMouseEvent* e) {
  ++gesture_;
  const int i = pick(e->localPos());
  if (e->button() == Qt::RightButton) {
    if (i > 0 && i + 1 < int(points_.size())) {
      points_.erase(points_.begin() + i);
      update();
      emit curveChanged(points_);
    }
    return;
  }
  if (e->button() != Qt::LeftButton) return;
  if (i >= 0) {
    dragging_ = i;
    return;
  }
  // A new point between its neighbours (never on an existing x).
  const auto [x, a] = fromWidget(e->localPos());
  if (x <= 0 || x >= 1) return;
  auto it = std::lower_bound(points_.begin(), points_.end(), x, [](const auto& q, double v) { return q.first < v; });
  if (it != points_.end() && std::abs(it->first - x) < 1e-6) return;
  dragging_ = int(it - points_.begin());
  points_.insert(it, {x, a});
  update();
  emit curveChanged(points_);
}

void OpacityCurveEditor::mouseMoveEvent(QMouseEvent* e) {
  if (dragging_ < 0) return;
  auto [x, a] = fromWidget(e->localPos());
  const std::size_t i = std::size_t(dragging_);
  if (i == 0) x = 0;
  else if (i + 1 == points_.size()) x = 1;
  else if (points_[i + 1].first - points_[i - 1].first > 2e-3) x = std::clamp(x, points_[i - 1].first + 1e-3, points_[i + 1].first - 1e-3);  // the order never changes
  else x = 0.5 * (points_[i - 1].first + points_[i + 1].first);  // neighbours too close to move between
  points_[i] = {x, a};
  update();
  emit curveChanged(points_);
}

void OpacityCurveEditor::mouseReleaseEvent(QMouseEvent*) { dragging_ = -1; }

} // namespace motiontf::gui
