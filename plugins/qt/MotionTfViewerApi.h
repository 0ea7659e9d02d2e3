#pragma once
// The motiontf viewer for Qt/VTK desktop hosts: the one header a host
// includes. It needs Qt only: the host links none of motiontf, and loads the
// plugin at run time with QPluginLoader:
//
//   QPluginLoader loader("/path/to/libmotiontf_viewer.so");
//   auto* factory = qobject_cast<MotionTfViewerFactory*>(loader.instance());
//   if (factory && factory->apiMajor() == MOTIONTF_VIEWER_API_MAJOR) {
//     MotionTfViewer* v = factory->create(parentWidget);
//     layout->addWidget(v->widget());
//     QObject::connect(v->widget(), SIGNAL(studyLoaded()), host, SLOT(onLoaded()));
//     v->openFolder("/data/study");
//   }
//
// The plugin's metadata ("MetaData" in QPluginLoader::metaData()) names the
// interface, its version and the motiontf version, so a host can check
// before loading.
//
// ABI rules:
// - The interface ID carries the major version: "org.motiontf.Viewer/1". A
//   major version changes only when a method of these classes changes or
//   goes away; qobject_cast to an older major then fails cleanly.
// - A minor version adds methods at the end of MotionTfViewer only (the vtable
//   grows at its end), never reorders or changes them; apiMinor() tells a host
//   which methods it may call. Enumerations and the signals below only grow.
// - Only Qt types cross the boundary (QString, QStringList, QByteArray,
//   QWidget*), and the host and the plugin must use the same Qt 5 major.
// - The widget emits, by name (connect with SIGNAL(): no moc of ours in the
//   host): studyLoaded(), loadFailed(QString), phaseChanged(int),
//   motionReady(), frameRendered().
#include <QList>
#include <QString>
#include <QStringList>
#include <QtPlugin>

class QByteArray;
class QWidget;

#define MOTIONTF_VIEWER_API_MAJOR 1
#define MOTIONTF_VIEWER_API_MINOR 1
#define MOTIONTF_VIEWER_IID "org.motiontf.Viewer/1"

// One embedded viewer. Owned by its widget: deleting the widget (or its
// parent) deletes the viewer.
class MotionTfViewer {
public:
  virtual QWidget* widget() = 0;

  // Opens a study folder in the background; the widget emits studyLoaded()
  // or loadFailed(sentence).
  virtual void openFolder(const QString& folder) = 0;
  // Opens DICOM files the host holds in memory (each entry one file's bytes):
  // they are written to a private folder first. Returns "" or a sentence.
  virtual QString openFiles(const QList<QByteArray>& files) = 0;
  virtual bool hasStudy() const = 0;
  virtual QString studyLabel() const = 0;  // the pseudonym: safe to show

  // One design per viewport (1, 2 or 4 side by side), each a preset name or
  // a design file. Returns "" or a sentence.
  virtual QString setDesigns(const QStringList& presetsOrFiles) = 0;

  // Linking to the host's phase: set ours, and follow phaseChanged(int).
  virtual int phaseCount() const = 0;
  virtual int phase() const = 0;
  virtual void setPhase(int phase) = 0;
  virtual void play() = 0;
  virtual void pause() = 0;

  // Linking to the host's camera: turn about the view-up axis, or a standard view.
  virtual void rotate(double degrees) = 0;
  enum class View { ShortAxis = 0, LongAxis = 1, Reset = 2 };
  virtual void setView(View view) = 0;

  // An annotated loop of what the viewports show (format by extension:
  // .mp4, .webm, .apng, .dcm, or a folder for PNG frames). Returns once it
  // is written, "" or a sentence; meanwhile the work runs on a thread of its
  // own and the host's events keep flowing (its window repaints, its timers
  // fire, and they may call the two methods below). One export at a time: a
  // call while one runs returns a sentence at once.
  virtual QString exportLoop(const QString& out, int width, int height, int beats) = 0;

  // Since minor version 1.
  // The fraction done of the export under way, or -1 when none runs.
  virtual double exportProgress() const = 0;
  // Stops the export under way: exportLoop then returns a sentence saying
  // so, and nothing is written.
  virtual void cancelExport() = 0;

protected:
  ~MotionTfViewer() = default;
};

class MotionTfViewerFactory {
public:
  virtual ~MotionTfViewerFactory() = default;
  virtual int apiMajor() const = 0;
  virtual int apiMinor() const = 0;
  virtual MotionTfViewer* create(QWidget* parent) = 0;
};

Q_DECLARE_INTERFACE(MotionTfViewerFactory, MOTIONTF_VIEWER_IID)
