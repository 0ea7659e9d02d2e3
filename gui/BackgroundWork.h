#pragma once
// The viewer's long work off the GUI thread: loading a study (or simulating
// a scene) and computing its motion. Progress, completion, failure and
// cancellation arrive as signals on the GUI thread; Cancel stops either at
// its next step.
#include "MotionTask.h"
#include "StudyInput.h"

#include <QObject>
#include <QString>
#include <QTimer>

#include <future>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace motiontf::gui {

class BackgroundWork : public QObject {
  Q_OBJECT
public:
  explicit BackgroundWork(QObject* parent = nullptr);
  ~BackgroundWork() override;

  void load(const std::string& input);                 // a load under way is cancelled first
  void computeMotion(std::shared_ptr<const Cine4D> cine);  // `cine` is kept alive until the work ends
  void cancel();                                       // both
  void cancelLoad();
  void cancelMotion();
  void dropMotion();                                   // the study changed: its motion work is cancelled and forgotten
  bool loading() const { return load_.valid(); }
  bool computingMotion() const { return motion_ != nullptr; }

signals:
  void progress(double fraction, const QString& what);
  void loaded(std::shared_ptr<motiontf::gui::LoadedInput> input);
  void loadFailed(const QString& sentence);
  void loadCancelled();
  void motionReady(std::shared_ptr<const motiontf::flow::MotionResult> motion, bool fromCache);
  void motionFailed(const QString& sentence);
  void motionCancelled();

private:
  void finishLoad(unsigned generation);
  void pruneAbandoned();  // forgets the cancelled loads that have ended
  void finishMotion(unsigned generation);

  std::shared_ptr<Progress> loadProgress_;
  std::shared_ptr<std::pair<double, std::string>> loadStatus_;
  std::shared_ptr<std::mutex> loadMutex_;
  std::future<LoadedInput> load_;
  std::vector<std::future<LoadedInput>> abandoned_;  // cancelled loads still winding down
  unsigned loadGeneration_ = 0, motionGeneration_ = 0;
  std::shared_ptr<const Cine4D> motionCine_;
  std::unique_ptr<flow::MotionTask> motion_;
  QTimer* progressTimer_ = nullptr;
};

} // namespace motiontf::gui
