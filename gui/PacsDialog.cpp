#include "PacsDialog.h"

#include "PacsNodes.h"
#include "ThreadPriority.h"

#include <QCheckBox>
#include <QCoreApplication>
#include <QComboBox>
#include <QDir>
#include <QFileDialog>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QHeaderView>
#include <QInputDialog>
#include <QLabel>
#include <QLineEdit>
#include <QProgressBar>
#include <QPushButton>
#include <QSpinBox>
#include <QStandardPaths>
#include <QTableWidget>
#include <QTimer>
#include <QVBoxLayout>

#include <atomic>
#include <mutex>
#include <thread>

namespace motiontf::gui {

namespace net = motiontf::dicom::net;

// One piece of network work on its own thread. The dialog polls it; the
// thread holds the state too, so closing the dialog mid-work is safe (the
// work is cancelled and finishes on its own; see Workers below).
struct PacsDialog::Work {
  enum class Kind { Echo, Search, Retrieve } kind;
  net::Node node;
  net::LocalEntity local;
  net::StudyQuery query;
  std::string uid;
  std::filesystem::path store;
  net::RetrieveOptions options;

  std::mutex mutex;  // guards what follows
  bool done = false;
  std::string error, what;
  double fraction = 0;
  std::vector<net::SeriesMatch> series;
  net::RetrieveResult result;

  Progress progress{[this](double f, const std::string& w) {
    const std::lock_guard lock(mutex);
    fraction = f, what = w;
  }};

  void run() {
    std::string err;
    std::vector<net::SeriesMatch> found;
    net::RetrieveResult r;
    try {
      if (kind == Kind::Echo) net::echo(node, local, progress);
      if (kind == Kind::Search) {
        const auto studies = net::findStudies(node, local, query, progress);
        for (std::size_t k = 0; k < studies.size(); ++k) {
          progress.report(double(k) / double(studies.size()), "searching: study " + std::to_string(k + 1) + " of " + std::to_string(studies.size()));
          for (auto& s : net::findSeries(node, local, studies[k].studyUid, "", progress))
            if (query.modality.empty() || s.modality == query.modality) found.push_back(std::move(s));
        }
      }
      if (kind == Kind::Retrieve) r = net::retrieve(node, local, uid, store, progress, options);
    } catch (const Cancelled&) {
      err = kind == Kind::Retrieve ? "The retrieval was cancelled; nothing was kept." : kind == Kind::Search ? "The search was cancelled." : "Cancelled.";
    } catch (const std::exception& e) {
      err = e.what();
    }
    const std::lock_guard lock(mutex);
    error = err, series = std::move(found), result = r, done = true;
  }
};

namespace {

// The work threads outlive their dialogs. They are joined, after a cancel,
// when the application quits, or at the latest when this registry goes (a
// function-local static: before DCMTK's own statics), so that none runs into
// the libraries' teardown.
class Workers {
public:
  static Workers& get() {
    static Workers w;
    return w;
  }
  void add(std::thread t, std::shared_ptr<Progress> cancel, std::shared_ptr<std::atomic<bool>> done) {
    const std::lock_guard lock(mutex_);
    for (auto it = list_.begin(); it != list_.end();) {  // the finished ones go
      if (*it->done) {
        it->thread.join();
        it = list_.erase(it);
      } else {
        ++it;
      }
    }
    list_.push_back({std::move(t), std::move(cancel), std::move(done)});
  }
  void stopAll() {
    std::vector<Entry> all;
    {
      const std::lock_guard lock(mutex_);
      all.swap(list_);
    }
    for (auto& e : all) e.cancel->cancel();
    for (auto& e : all) e.thread.join();
  }
  ~Workers() { stopAll(); }

private:
  struct Entry {
    std::thread thread;
    std::shared_ptr<Progress> cancel;
    std::shared_ptr<std::atomic<bool>> done;
  };
  std::mutex mutex_;
  std::vector<Entry> list_;
};

} // namespace

PacsDialog::PacsDialog(QWidget* parent) : QDialog(parent) {
  static const bool joinOnQuit = [] {
    if (QCoreApplication::instance()) QObject::connect(QCoreApplication::instance(), &QCoreApplication::aboutToQuit, [] { Workers::get().stopAll(); });
    return true;
  }();
  (void)joinOnQuit;
  setWindowTitle(tr("Open from PACS"));
  net::NodeConfig config;
  QString configProblem;
  try {
    config = net::loadNodeConfig();
  } catch (const std::exception& e) {
    configProblem = QString::fromStdString(e.what());
  }

  nodes_ = new QComboBox;
  nodes_->addItem(tr("(as typed below)"));
  for (const auto& n : config.nodes)
    nodes_->addItem(QString::fromStdString(n.name), QStringList{QString::fromStdString(n.aeTitle), QString::fromStdString(n.host), QString::number(n.port)});
  aet_ = new QLineEdit("ORTHANC");
  host_ = new QLineEdit("127.0.0.1");
  port_ = new QSpinBox;
  port_->setRange(1, 65535);
  port_->setValue(4242);
  ourAet_ = new QLineEdit(QString::fromStdString(config.local.aeTitle));
  echoButton_ = new QPushButton(tr("Echo"));
  auto* remember = new QPushButton(tr("Remember…"));
  remember->setToolTip(tr("Keep this node in the PACS node list under a name"));
  auto* nodeRow = new QHBoxLayout;
  for (QWidget* w : std::initializer_list<QWidget*>{new QLabel(tr("AE title")), aet_, new QLabel(tr("host")), host_, new QLabel(tr("port")), port_, echoButton_, remember})
    nodeRow->addWidget(w);

  dateFrom_ = new QLineEdit;
  dateFrom_->setPlaceholderText("YYYYMMDD");
  dateTo_ = new QLineEdit;
  dateTo_->setPlaceholderText("YYYYMMDD");
  modality_ = new QLineEdit("MR");
  description_ = new QLineEdit;
  searchButton_ = new QPushButton(tr("Search"));
  auto* searchRow = new QHBoxLayout;
  for (QWidget* w : std::initializer_list<QWidget*>{new QLabel(tr("from")), dateFrom_, new QLabel(tr("to")), dateTo_, new QLabel(tr("modality")),
                                                    modality_, new QLabel(tr("description")), description_, searchButton_})
    searchRow->addWidget(w);

  table_ = new QTableWidget(0, 6);
  table_->setHorizontalHeaderLabels({tr("Study"), tr("Date"), tr("Modality"), tr("Series"), tr("Instances"), tr("Description")});
  table_->horizontalHeader()->setStretchLastSection(true);
  table_->setSelectionBehavior(QAbstractItemView::SelectRows);
  table_->setSelectionMode(QAbstractItemView::SingleSelection);
  table_->setEditTriggers(QAbstractItemView::NoEditTriggers);

  store_ = new QLineEdit(QDir(QStandardPaths::writableLocation(QStandardPaths::AppDataLocation)).filePath("studies"));
  auto* browse = new QPushButton(tr("Browse…"));
  auto* storeRow = new QHBoxLayout;
  storeRow->addWidget(store_);
  storeRow->addWidget(browse);
  anonymise_ = new QCheckBox(tr("Anonymise on the way in (DICOM PS3.15 basic profile)"));

  bar_ = new QProgressBar;
  bar_->setRange(0, 1000);
  bar_->setValue(0);
  status_ = new QLabel(configProblem);
  status_->setWordWrap(true);
  retrieveButton_ = new QPushButton(tr("Retrieve && open"));
  retrieveButton_->setDefault(true);
  cancelButton_ = new QPushButton(tr("Cancel"));
  cancelButton_->setEnabled(false);
  auto* close = new QPushButton(tr("Close"));
  auto* buttons = new QHBoxLayout;
  buttons->addWidget(bar_, 1);
  buttons->addWidget(retrieveButton_);
  buttons->addWidget(cancelButton_);
  buttons->addWidget(close);

  auto* form = new QFormLayout;
  form->addRow(tr("Node"), nodes_);
  form->addRow(QString(), nodeRow);
  form->addRow(tr("Our AE title"), ourAet_);
  form->addRow(tr("Search"), searchRow);
  auto* layout = new QVBoxLayout(this);
  layout->addLayout(form);
  layout->addWidget(table_, 1);
  auto* storeForm = new QFormLayout;
  storeForm->addRow(tr("Study store"), storeRow);
  storeForm->addRow(QString(), anonymise_);
  layout->addLayout(storeForm);
  layout->addWidget(status_);
  layout->addLayout(buttons);

  timer_ = new QTimer(this);
  timer_->setInterval(50);
  connect(timer_, &QTimer::timeout, this, &PacsDialog::poll);
  connect(nodes_, qOverload<int>(&QComboBox::currentIndexChanged), this, &PacsDialog::nodeChosen);
  connect(searchButton_, &QPushButton::clicked, this, &PacsDialog::search);
  connect(retrieveButton_, &QPushButton::clicked, this, &PacsDialog::retrieveSelected);
  connect(echoButton_, &QPushButton::clicked, this, [this] {
    auto w = std::make_shared<Work>();
    w->kind = Work::Kind::Echo;
    start(w);
  });
  connect(cancelButton_, &QPushButton::clicked, this, [this] {
    if (work_) work_->progress.cancel();
  });
  connect(close, &QPushButton::clicked, this, &QDialog::reject);
  connect(remember, &QPushButton::clicked, this, [this] {
    bool ok = false;
    const QString name = QInputDialog::getText(this, tr("Remember the node"), tr("Name"), QLineEdit::Normal,
                                               nodes_->currentIndex() > 0 ? nodes_->currentText() : QString(), &ok).trimmed();
    if (!ok || name.isEmpty()) return;
    try {
      net::NodeConfig c = net::loadNodeConfig();
      net::Node n;
      n.name = name.toStdString(), n.aeTitle = aet_->text().trimmed().toStdString(), n.host = host_->text().trimmed().toStdString(), n.port = port_->value();
      bool replaced = false;
      for (auto& k : c.nodes)
        if (k.name == n.name) k = n, replaced = true;
      if (!replaced) c.nodes.push_back(n);
      c.local.aeTitle = ourAet_->text().trimmed().toStdString();
      net::saveNodeConfig(c);
      if (nodes_->findText(name) < 0) nodes_->addItem(name);
      nodes_->setItemData(nodes_->findText(name), QStringList{aet_->text().trimmed(), host_->text().trimmed(), QString::number(port_->value())});
      showStatus(tr("%1 is in the PACS node list.").arg(name));
    } catch (const std::exception& e) {
      showStatus(QString::fromStdString(e.what()));
    }
  });
  connect(browse, &QPushButton::clicked, this, [this] {
    const QString d = QFileDialog::getExistingDirectory(this, tr("Study store"), store_->text());
    if (!d.isEmpty()) store_->setText(d);
  });
  connect(table_, &QTableWidget::cellDoubleClicked, this, [this] { retrieveSelected(); });
  resize(900, 520);
}

PacsDialog::~PacsDialog() {
  if (work_) work_->progress.cancel();  // its thread ends on its own; the state is shared with it
}

void PacsDialog::nodeChosen(int index) {
  const QStringList v = nodes_->itemData(index).toStringList();
  if (v.size() != 3) return;
  setNode(v[0], v[1], v[2].toInt());
}

void PacsDialog::setNode(const QString& aeTitle, const QString& host, int port) {
  aet_->setText(aeTitle);
  host_->setText(host);
  port_->setValue(port);
}
void PacsDialog::setStore(const QString& folder) { store_->setText(folder); }
int PacsDialog::resultCount() const { return table_->rowCount(); }
void PacsDialog::selectRow(int row) { table_->selectRow(row); }
QString PacsDialog::label(int row) const { return table_->item(row, 0) ? table_->item(row, 0)->text() : QString(); }
QString PacsDialog::status() const { return status_->text(); }
bool PacsDialog::busy() const { return work_ != nullptr; }

void PacsDialog::search() {
  auto w = std::make_shared<Work>();
  w->kind = Work::Kind::Search;
  w->query.dateFrom = dateFrom_->text().trimmed().toStdString();
  w->query.dateTo = dateTo_->text().trimmed().toStdString();
  w->query.modality = modality_->text().trimmed().toUpper().toStdString();
  w->query.description = description_->text().trimmed().toStdString();
  start(w);
}

void PacsDialog::retrieveSelected() {
  const auto rows = table_->selectionModel()->selectedRows();
  if (rows.isEmpty()) {
    showStatus(tr("Choose a series in the list first."));
    return;
  }
  auto w = std::make_shared<Work>();
  w->kind = Work::Kind::Retrieve;
  w->uid = table_->item(rows.first().row(), 0)->data(Qt::UserRole).toString().toStdString();
  w->options.studyUid = table_->item(rows.first().row(), 0)->data(Qt::UserRole + 1).toString().toStdString();
  w->store = store_->text().trimmed().toStdString();
  w->options.anonymise = anonymise_->isChecked();
  if (w->store.empty()) {
    showStatus(tr("Choose a study store folder first."));
    return;
  }
  start(w);
}

void PacsDialog::start(std::shared_ptr<Work> w) {
  if (work_) return;  // one piece of work at a time
  w->node.aeTitle = aet_->text().trimmed().toStdString();
  w->node.host = host_->text().trimmed().toStdString();
  w->node.port = port_->value();
  w->local.aeTitle = ourAet_->text().trimmed().toStdString();
  work_ = w;
  for (QWidget* b : {static_cast<QWidget*>(searchButton_), static_cast<QWidget*>(retrieveButton_), static_cast<QWidget*>(echoButton_)}) b->setEnabled(false);
  cancelButton_->setEnabled(true);  // a search or an echo waits on the node too
  bar_->setValue(0);
  showStatus(w->kind == Work::Kind::Search ? tr("Searching…") : w->kind == Work::Kind::Echo ? tr("Asking the node…") : tr("Retrieving…"));
  auto finished = std::make_shared<std::atomic<bool>>(false);
  Workers::get().add(std::thread([w, finished] {
                       lowerThisThreadPriority();
                       w->run();
                       *finished = true;
                     }),
                     std::shared_ptr<Progress>(w, &w->progress), finished);
  timer_->start();
}

void PacsDialog::poll() {
  if (!work_) return;
  std::shared_ptr<Work> w = work_;
  const std::lock_guard lock(w->mutex);
  if (!w->done) {
    bar_->setValue(int(w->fraction * 1000));
    if (!w->what.empty()) status_->setText(QString::fromStdString(w->what));
    return;
  }
  timer_->stop();
  work_.reset();
  for (QWidget* b : {static_cast<QWidget*>(searchButton_), static_cast<QWidget*>(retrieveButton_), static_cast<QWidget*>(echoButton_)}) b->setEnabled(true);
  cancelButton_->setEnabled(false);
  if (!w->error.empty()) {
    bar_->setValue(0);
    showStatus(QString::fromStdString(w->error));
    emit failed(QString::fromStdString(w->error));
    return;
  }
  bar_->setValue(1000);
  if (w->kind == Work::Kind::Echo) showStatus(QString::fromStdString(w->node.describe() + " answers."));
  if (w->kind == Work::Kind::Search) {
    table_->setRowCount(int(w->series.size()));
    for (int r = 0; r < int(w->series.size()); ++r) {
      const auto& s = w->series[std::size_t(r)];
      const QStringList cells = {QString::fromStdString(s.label), QString::fromStdString(s.date), QString::fromStdString(s.modality),
                                 s.number < 0 ? QString("-") : QString::number(s.number), s.instances < 0 ? QString("-") : QString::number(s.instances),
                                 QString::fromStdString(s.description)};
      for (int c = 0; c < cells.size(); ++c) table_->setItem(r, c, new QTableWidgetItem(cells[c]));
      table_->item(r, 0)->setData(Qt::UserRole, QString::fromStdString(s.seriesUid));
      table_->item(r, 0)->setData(Qt::UserRole + 1, QString::fromStdString(s.studyUid));
    }
    if (!w->series.empty()) table_->selectRow(0);
    showStatus(tr("%n series found.", nullptr, int(w->series.size())));
    emit searched(int(w->series.size()));
  }
  if (w->kind == Work::Kind::Retrieve) {
    showStatus(tr("Retrieved %1 instances of %2.").arg(w->result.instances).arg(QString::fromStdString(w->result.label)));
    emit retrieved(QString::fromStdString(w->result.folder.string()));
  }
}

void PacsDialog::showStatus(const QString& sentence) { status_->setText(sentence); }

void PacsDialog::reject() {
  if (work_) work_->progress.cancel();
  QDialog::reject();
}

} // namespace motiontf::gui
