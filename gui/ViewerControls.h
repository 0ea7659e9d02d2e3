#pragma once
// The viewer's side panel: layout, TF editor (preset, expressions, colour
// map, opacity curve over its histogram, undo/redo, design files), playback,
// standard DVR, linking, standard views, progress and status, series table.
// Only the widgets: the viewer connects them.
#include <QWidget>

class QCheckBox;
class QComboBox;
class QDoubleSpinBox;
class QLabel;
class QLineEdit;
class QProgressBar;
class QPushButton;
class QSlider;
class QTableView;

namespace motiontf::gui {

class OpacityCurveEditor;
class SeriesTableModel;

struct ViewerControls {
  QWidget* panel = nullptr;
  QComboBox *layout = nullptr, *presets = nullptr, *colourMap = nullptr;
  QLineEdit *colourEdit = nullptr, *opacityEdit = nullptr;
  QLabel *errorLabel = nullptr, *phaseLabel = nullptr, *status = nullptr;
  QPushButton *playButton = nullptr, *cancel = nullptr, *computeMotion = nullptr, *undoButton = nullptr, *redoButton = nullptr, *saveDesign = nullptr, *loadDesign = nullptr;
  QPushButton *shortAxis = nullptr, *longAxis = nullptr, *resetView = nullptr;
  QSlider* slider = nullptr;
  QProgressBar* progress = nullptr;
  QDoubleSpinBox* fps = nullptr;
  QCheckBox *dvrToggle = nullptr, *linkCameras = nullptr, *linkPhases = nullptr;
  OpacityCurveEditor* curve = nullptr;
  SeriesTableModel* seriesModel = nullptr;
  QTableView* seriesTable = nullptr;
};

// Builds the panel (fixed width: messages wrap inside, the viewports never jump).
ViewerControls buildViewerControls(QWidget* parent);

} // namespace motiontf::gui
