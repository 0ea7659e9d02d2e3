// The study panel's series table in a real widget under Xvfb: every series is
// listed with its cine geometry and label, the cine stack is marked, and no
// cell or tooltip holds patient identity.
#include "CineSeriesWriter.h"
#include "SeriesTableModel.h"
#include "SyntheticSeries.h"
#include "QtTestMain.h"
#include "TestData.h"

#include <QApplication>
#include <QHeaderView>
#include <QTableView>
#include <QtTest/QtTest>

using namespace motiontf;
namespace fs = std::filesystem;

class SeriesTableModelTest : public QObject {
  Q_OBJECT
private slots:
  void listsSeriesAndMarksTheCine() {
    test::ScratchDir dir;
    dicom::SeriesWriteOptions cine;
    cine.seriesNumber = 4;
    dicom::writeCineSeries(test::makeSyntheticCine(), dir.path, cine);
    test::SyntheticSpec one;
    one.size = {8, 8, 1, 1};
    dicom::SeriesWriteOptions loc;
    loc.seriesNumber = 1;
    loc.filePrefix = "LOC";
    dicom::writeCineSeries(test::makeSyntheticCine(one), dir.path, loc);

    gui::SeriesTableModel model;
    model.setScan(dicom::scanPath(dir.path));
    QTableView view;
    view.setModel(&model);
    view.resize(900, 200);
    view.show();
    QVERIFY(QTest::qWaitForWindowExposed(&view));

    QCOMPARE(model.rowCount(), 2);
    QCOMPARE(model.selectedRow(), 1);
    QCOMPARE(model.data(model.index(1, gui::SeriesTableModel::Slices)).toInt(), 5);
    QCOMPARE(model.data(model.index(1, gui::SeriesTableModel::Phases)).toInt(), 6);
    QCOMPARE(model.data(model.index(1, gui::SeriesTableModel::Matrix)).toString(), QString("24 x 20"));
    QCOMPARE(model.data(model.index(1, gui::SeriesTableModel::Cine)).toString(), QString("yes (selected)"));
    QCOMPARE(model.data(model.index(0, gui::SeriesTableModel::Cine)).toString(), QString("no"));
    QVERIFY(model.data(model.index(0, 0), Qt::ToolTipRole).toString().contains("single image"));
    QCOMPARE(view.horizontalHeader()->count(), int(gui::SeriesTableModel::ColumnCount));
    // The view lays out the study's cell, which shows the pseudonym.
    QVERIFY(view.visualRect(model.index(1, gui::SeriesTableModel::Study)).isValid());
    QVERIFY(model.data(model.index(1, gui::SeriesTableModel::Study)).toString().startsWith("ST-"));
    noIdentityAnywhere(model, {"Phantom", "Synthetic", "SYNTHETIC"});
  }

  void realSeriesShowNoPatientIdentity() {
    const fs::path dir = test::sunnybrook("SCD0000101");
    if (!fs::exists(dir)) QSKIP("real data not found under ../shared/data");
    gui::SeriesTableModel model;
    model.setScan(dicom::scanPath(dir));
    QCOMPARE(model.rowCount(), 1);
    QCOMPARE(model.data(model.index(0, gui::SeriesTableModel::Slices)).toInt(), 12);
    QCOMPARE(model.data(model.index(0, gui::SeriesTableModel::Phases)).toInt(), 20);
    QCOMPARE(model.data(model.index(0, gui::SeriesTableModel::SliceSpacing)).toString(), QString("10.00 mm"));
    noIdentityAnywhere(model, {"SCD0000101"});
  }

private:
  static void noIdentityAnywhere(const gui::SeriesTableModel& m, const QStringList& identity) {
    for (int r = 0; r < m.rowCount(); ++r)
      for (int c = 0; c < m.columnCount(); ++c)
        for (int role : {int(Qt::DisplayRole), int(Qt::ToolTipRole)})
          for (const auto& id : identity) QVERIFY2(!m.data(m.index(r, c), role).toString().contains(id), qPrintable(id));
  }
};

int main(int argc, char** argv) {
  QApplication app(argc, argv);
  SeriesTableModelTest t;
  return motiontf::test::runQtTests(t, argc, argv);
}
#include "SeriesTableModelTest.moc"
