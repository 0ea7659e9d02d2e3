#pragma once
// The study viewer a host workstation embeds: one
// widget that takes a study folder, a phantom scene or a loaded Cine4D and
// brings its own viewport (QVTKOpenGLStereoWidget: VTK's camera and
// interaction drive our ray caster, whose composed frame VTK shows), TF
// editor (preset, colour and opacity expressions with inline validation; the
// last valid design stays rendered) and cine playback. Loading and flow run
// in the background with progress and Cancel; the window never waits on them.
// A facade over its parts: ViewportScene (the VTK scene of one viewport),
// FrameWorker (frames through the frame pipeline, off the GUI thread),
// DesignHistory (undo and redo), BackgroundWork (loading and motion),
// SessionFile (sessions as JSON). VTK and ITK headers stay out of this one.
#include <QString>
#include <QWidget>

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

class QImage;
class QKeyEvent;

namespace motiontf {
class Cine4D;
namespace render {
struct Camera;
class StudyInputs;
}
namespace tf {
struct TfDesign;
}
} // namespace motiontf

namespace motiontf::gui {

struct LoopTile;

class StudyViewer : public QWidget {
  Q_OBJECT
public:
  explicit StudyViewer(QWidget* parent = nullptr);
  ~StudyViewer() override;

  // A study folder, a scene file or a built-in scene name: loaded in the
  // background; studyLoaded() or loadFailed(sentence) follows.
  void openStudy(const QString& pathOrScene);
  void setStudy(std::shared_ptr<const Cine4D> cine);
  bool hasStudy() const;
  QString studyLabel() const;   // pseudonymous, safe to show
  QString studySource() const;  // what was opened (a path: may hold identity, never shown)
  // How the loaded study is remembered (recent list, sessions): the path, or
  // a reference that repeats no identity (rememberedStudy, StudyInput.h).
  QString rememberedSource() const;
  // One sentence when the loaded series still carries a patient name or ID
  // and is not marked de-identified (empty otherwise, and for scenes).
  QString identityWarning() const;

  // Validates and, when valid, renders; returns the error ("" when valid).
  QString setOpacityExpression(const QString& text);
  QString setColourExpression(const QString& text);
  bool setPreset(const QString& name);
  QString designName() const;
  bool setColourMap(const QString& name);
  void setOpacityCurve(const std::vector<std::pair<double, double>>& points);
  std::vector<std::pair<double, double>> opacityCurve() const;
  std::string designKey(int viewport) const;  // TfDesign::key of the viewport's design
  // Design edits of the active viewport can be undone and redone.
  void undo();
  void redo();
  bool canUndo() const;
  bool canRedo() const;
  // Design files (JSON, versioned): "" on success, else the sentence shown.
  QString saveDesign(const QString& path);
  QString loadDesign(const QString& path);
  QString designError() const;  // the inline message shown, "" when the design is valid

  int phase() const;
  int phaseCount() const;
  void setPhase(int phase);
  void play();
  void pause();
  bool isPlaying() const;
  // Playback advances a phase only once the last one is on screen, so
  // phases never skip; the speed is at most this.
  void setFramesPerSecond(double fps);
  double framesPerSecond() const;
  // The chain of flow (on by default): frames are composed from the last n
  // of the cycle. While it is on, motion is computed whatever the design reads.
  void setChainOfFlow(bool on);
  bool hasMotion() const;

  // What viewport i shows: its phase, the frames its chain followed (1: the
  // raw frame) out of the full history, and whether it came from the
  // viewport's cycle of composed frames made earlier.
  struct ShownFrame {
    int phase = -1, history = 0, fullHistory = 0;
    bool fromCycle = false;
    int width = 0, height = 0;      // as cast: half the viewport's while previewing an edit or moving
    std::uint64_t serial = 0;       // which request it answers; increases from frame to frame
    std::string designKey;          // the design it shows (TfDesign::key)
  };
  ShownFrame shownFrame(int viewport) const;
  // An edit's first frame is a preview (half the size; a quarter in a drag)
  // unless it is a single edit and the viewport's last full frame took no
  // longer than this from the worker to the screen: then the full frame
  // comes as soon as a preview would, and the preview would only delay it.
  // 50 ms by default; 0: every edit previews first.
  void setEditBudgetMs(double ms);
  double editBudgetMs() const;
  // The viewport's last full frame cast for the screen: its time in the
  // worker and on screen (ms; infinite before the first).
  double lastFullFrameMs(int viewport) const;
  // The GUI thread's time to show the viewport's last frame (ms: our image
  // to VTK and its Render(); infinite before the first).
  double lastOnScreenMs(int viewport) const;
  // The viewport's whole cycle is composed for its current view (filled in
  // the background once the camera rests): playback from here on needs no casting.
  bool cycleComplete(int viewport) const;
  // The camera viewport i casts with at full resolution (ours, from VTK's).
  render::Camera renderCamera(int viewport) const;
  // What an exported loop shows: the visible viewports' designs, cameras and
  // phase offsets, and the study they read (null without a study).
  std::vector<LoopTile> exportTiles() const;
  std::shared_ptr<render::StudyInputs> studyInputs() const;

  // Side by side: 1, 2 or 4 viewports on the same study and phase, each with
  // its own design; the TF editor edits the active one. Cameras are linked
  // unless unlinked: moving one moves the others.
  void setViewportCount(int n);
  int viewportCount() const;
  void setActiveViewport(int i);
  int activeViewport() const;
  bool setViewportPreset(int i, const QString& preset);
  QString viewportDesignName(int i) const;
  void setCamerasLinked(bool linked);
  // Phase linked (the default): every viewport shows the same phase. Unlinked:
  // stepping moves only the active viewport (to compare, say, end-diastole
  // with end-systole); playback advances all, keeping their offsets.
  void setPhasesLinked(bool linked);
  int viewportPhase(int i) const;
  // Viewport i shows the standard DVR of intensity by VTK's own volume mapper
  // (the design's colour map and curve), instead of our composed frame.
  void setStandardDvr(int i, bool on);
  bool standardDvr(int i) const;
  // Turns viewport i's camera about the view up axis, as a drag would.
  void rotateViewport(int i, double degrees);
  // Standard anatomical views from the DICOM orientation, for the active
  // viewport (linked ones follow): looking along the slice normal (short
  // axis for a short-axis stack), or across the slices with the normal up.
  enum class View { ShortAxis, LongAxis, Reset };
  void setStandardView(View v);
  // Viewport i's direction of projection (unit, world).
  std::array<double, 3> viewDirection(int i) const;

  // Sessions: the open study, each viewport's design, the layout, cameras and
  // phase, as JSON. Restoring reopens the study in the background.
  QString saveSession(const QString& path) const;
  QString restoreSession(const QString& path);

  // Viewport i's camera position (world mm).
  std::array<double, 3> cameraPosition(int i) const;

  // The last composed frame shown in viewport i (RGB, top row first); null before the first.
  QImage currentFrame(int viewport = -1) const;
  // Where viewport i is drawn, in this widget's coordinates.
  QRect viewportRect(int viewport) const;
  // A frame to show is being made or waits to be made (background filling of the cycle does not count).
  bool isRendering() const;
  // Busy with loading or motion (progress shown).
  bool isBusy() const;
  void cancelWork();
  // Motion cancelled or failed stays so through edits; this (the Compute
  // motion button) starts it again.
  void computeMotionAgain();

signals:
  void studyLoaded();
  void loadFailed(const QString& sentence);
  void loadCancelled();
  void phaseChanged(int phase);
  void frameRendered();
  void motionReady();

protected:
  void keyPressEvent(QKeyEvent* e) override;

private:
  struct Impl;
  std::unique_ptr<Impl> d_;
  void buildUi();
  void connectWork();
  void requestRender();
  void cameraMoved(int viewport);
  void renderNow();
  void renderViewport(int i);
  void pollFrames();
  void advancePlayback();
  void startMotionIfNeeded();
  void applyDesign(const tf::TfDesign& design, bool record = true);
  void applySession();
  QString editExpression(const QString& text, bool opacity);
  void refreshEditor();
  void updateHistogram();
  void pollHistogram();
  void showError(const QString& sentence);
};

} // namespace motiontf::gui
