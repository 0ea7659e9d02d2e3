#pragma once
// The opacity curve of a design, drawn over the histogram of the value that
// drives it: click to add a point, drag to move one, right-click to delete
// one (the two end points stay, at x = 0 and x = 1, and move only up and down).
#include <QWidget>

#include <utility>
#include <vector>

namespace motiontf::gui {

class OpacityCurveEditor : public QWidget {
  Q_OBJECT
public:
  using Points = std::vector<std::pair<double, double>>;
  explicit OpacityCurveEditor(QWidget* parent = nullptr);
  void setCurve(const Points& points);
  const Points& curve() const { return points_; }
  // Counts per bin over [0,1] (drawn on a log scale).
  void setHistogram(std::vector<double> bins);
  const std::vector<double>& histogram() const { return histogram_; }
  QSize sizeHint() const override { return {320, 140}; }

  // Widget coordinates of a curve point (for tests that drive the mouse).
  QPointF toWidget(double x, double a) const;
  // One gesture per mouse press: a click that adds a point and drags it on,
  // or a drag of a point, is one; `dragging` while its button is held.
  int gesture() const { return gesture_; }
  bool dragging() const { return dragging_ >= 0; }

signals:
  void curveChanged(const Points& points);

protected:
  void paintEvent(QPaintEvent*) override;
  void mousePressEvent(QMouseEvent* e) override;
  void mouseMoveEvent(QMouseEvent* e) override;
  void mouseReleaseEvent(QMouseEvent* e) override;

private:
  std::pair<double, double> fromWidget(QPointF p) const;
  int pick(QPointF p) const;
  Points points_{{0, 0}, {1, 1}};
  std::vector<double> histogram_;
  int dragging_ = -1;
  int gesture_ = 0;
};

} // namespace motiontf::gui
