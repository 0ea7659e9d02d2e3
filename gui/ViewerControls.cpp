#include "ViewerControls.h"

#include "OpacityCurveEditor.h"
#include "SeriesTableModel.h"
#include "TfDesign.h"

#include <QCheckBox>
#include <QComboBox>
#include <QDoubleSpinBox>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QHeaderView>
#include <QLabel>
#include <QLineEdit>
#include <QProgressBar>
#include <QPushButton>
#include <QSlider>
#include <QTableView>

namespace motiontf::gui {

ViewerControls buildViewerControls(QWidget* parent) {
  ViewerControls c;
  c.panel = new QWidget(parent);
  QWidget* p = c.panel;
  auto* form = new QFormLayout(p);
  auto named = [](auto* w, const char* name) {
    w->setObjectName(name);
    return w;
  };
  c.layout = named(new QComboBox(p), "layout");
  c.layout->addItems({QObject::tr("1 viewport"), QObject::tr("2 side by side"), QObject::tr("2 x 2")});
  c.presets = named(new QComboBox(p), "preset");
  for (const auto& n : tf::presetNames()) c.presets->addItem(QString::fromStdString(n));
  c.presets->setCurrentText("fig10-standard-dvr");
  c.colourEdit = named(new QLineEdit("lut(I)", p), "colourExpression");
  c.opacityEdit = named(new QLineEdit("I", p), "opacityExpression");
  c.errorLabel = named(new QLabel(p), "designError");
  c.errorLabel->setStyleSheet("color: #c0392b");
  c.errorLabel->setWordWrap(true);
  form->addRow(QObject::tr("Layout"), c.layout);
  form->addRow(QObject::tr("Preset"), c.presets);
  form->addRow(QObject::tr("Colour"), c.colourEdit);
  form->addRow(QObject::tr("Opacity"), c.opacityEdit);
  form->addRow(c.errorLabel);
  c.colourMap = named(new QComboBox(p), "colourMap");
  for (const auto& n : tf::colourMapNames()) c.colourMap->addItem(QString::fromStdString(n));
  form->addRow(QObject::tr("Colour map"), c.colourMap);
  c.curve = named(new OpacityCurveEditor(p), "opacityCurve");
  c.curve->setToolTip(QObject::tr("Opacity against the opacity expression's value, over its histogram: click adds a point, drag moves it, right-click deletes it"));
  form->addRow(c.curve);
  auto row = [&](std::initializer_list<QPushButton*> buttons) {
    auto* w = new QWidget(p);
    auto* l = new QHBoxLayout(w);
    l->setContentsMargins(0, 0, 0, 0);
    for (auto* b : buttons) b->setParent(w), l->addWidget(b);
    form->addRow(w);
  };
  c.undoButton = named(new QPushButton(QObject::tr("Undo")), "undo");
  c.redoButton = named(new QPushButton(QObject::tr("Redo")), "redo");
  c.saveDesign = new QPushButton(QObject::tr("Save…"));
  c.loadDesign = new QPushButton(QObject::tr("Load…"));
  row({c.undoButton, c.redoButton, c.saveDesign, c.loadDesign});
  c.playButton = named(new QPushButton(QObject::tr("Play"), p), "play");
  c.slider = named(new QSlider(Qt::Horizontal, p), "phaseSlider");
  c.slider->setEnabled(false);
  form->addRow(c.playButton, c.slider);
  c.fps = named(new QDoubleSpinBox(p), "fps");
  c.fps->setRange(0.5, 60);
  c.fps->setSuffix(QObject::tr(" frames/s"));
  form->addRow(QObject::tr("Speed"), c.fps);
  c.dvrToggle = named(new QCheckBox(QObject::tr("Standard DVR (VTK's volume mapper)"), p), "standardDvr");
  form->addRow(c.dvrToggle);
  c.linkCameras = named(new QCheckBox(QObject::tr("Link cameras"), p), "linkCameras");
  c.linkCameras->setChecked(true);
  c.linkPhases = named(new QCheckBox(QObject::tr("Link phases"), p), "linkPhases");
  c.linkPhases->setChecked(true);
  form->addRow(c.linkCameras, c.linkPhases);
  c.shortAxis = new QPushButton(QObject::tr("Short axis"));
  c.longAxis = new QPushButton(QObject::tr("Long axis"));
  c.resetView = new QPushButton(QObject::tr("Reset"));
  row({c.shortAxis, c.longAxis, c.resetView});
  c.phaseLabel = new QLabel(QObject::tr("no study"), p);
  c.phaseLabel->setWordWrap(true);
  form->addRow(c.phaseLabel);
  c.progress = new QProgressBar(p);
  c.progress->setVisible(false);
  c.cancel = new QPushButton(QObject::tr("Cancel"), p);
  c.cancel->setVisible(false);
  form->addRow(c.progress, c.cancel);
  // Shown once motion was cancelled or failed: edits do not start it again, this does.
  c.computeMotion = new QPushButton(QObject::tr("Compute motion"), p);
  c.computeMotion->setObjectName("computeMotion");
  c.computeMotion->setVisible(false);
  form->addRow(QString(), c.computeMotion);
  c.status = named(new QLabel(p), "status");
  c.status->setWordWrap(true);
  form->addRow(c.status);
  c.seriesModel = new SeriesTableModel(p);
  c.seriesTable = named(new QTableView(p), "series");
  c.seriesTable->setModel(c.seriesModel);
  c.seriesTable->setSelectionBehavior(QAbstractItemView::SelectRows);
  c.seriesTable->horizontalHeader()->setSectionResizeMode(QHeaderView::ResizeToContents);
  c.seriesTable->setVisible(false);
  form->addRow(c.seriesTable);
  p->setFixedWidth(340);
  return c;
}

} // namespace motiontf::gui
