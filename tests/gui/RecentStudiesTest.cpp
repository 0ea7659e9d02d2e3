// Recent studies: newest first, each source once, at most `keep`; the menu
// shows pseudonymous labels only, never the path (folder names are often the
// patient ID, as in the Sunnybrook data).
#include "RecentStudies.h"
#include "TestData.h"

#include <QCoreApplication>
#include <QtTest/QtTest>

#include <fstream>
#include <iterator>

using motiontf::gui::RecentStudies;

class RecentStudiesTest : public QObject {
  Q_OBJECT
private slots:
  void keepsNewestFirstAndShowsNoPath() {
    motiontf::test::ScratchDir dir;
    QSettings settings(QString::fromStdString((dir.path / "recent.ini").string()), QSettings::IniFormat);
    RecentStudies recent(settings, 3);
    recent.add("ST-AAAA-0001", "/data/SCD0000101");
    recent.add("ST-BBBB-0002", "/data/SCD0000301");
    recent.add("ST-AAAA-0001", "/data/SCD0000101");  // again: moves to the top, not twice
    recent.add("ST-CCCC-0003", "/data/SCD0000401");
    recent.add("ST-DDDD-0004", "/data/SCD0000501");
    const auto e = recent.entries();
    QCOMPARE(int(e.size()), 3);
    QCOMPARE(e[0].label, QString("ST-DDDD-0004"));
    QCOMPARE(e[1].label, QString("ST-CCCC-0003"));
    QCOMPARE(e[2].label, QString("ST-AAAA-0001"));
    QCOMPARE(e[2].source, QString("/data/SCD0000101"));
    QCOMPARE(recent.menuTexts(), (QStringList{"ST-DDDD-0004", "ST-CCCC-0003", "ST-AAAA-0001"}));  // what the File menu shows
    for (const QString& t : recent.menuTexts()) QVERIFY2(!t.contains("SCD"), qPrintable(t));
    // Persisted: a new reader sees the same list.
    QSettings again(QString::fromStdString((dir.path / "recent.ini").string()), QSettings::IniFormat);
    QCOMPARE(RecentStudies(again, 3).menuTexts(), recent.menuTexts());
    // The same study remembered anew (without the path that named the
    // patient) replaces its old entry: no copy of that path stays behind.
    recent.add("ST-AAAA-0001", "motiontf-study:series=0123456789abcdef;below=/data");
    const auto now = recent.entries();
    QCOMPARE(int(now.size()), 3);
    QCOMPARE(now[0].source, QString("motiontf-study:series=0123456789abcdef;below=/data"));
    for (const auto& entry : now) QVERIFY2(entry.source != "/data/SCD0000101", qPrintable(entry.source));
    std::ifstream file(dir.path / "recent.ini");
    const std::string text((std::istreambuf_iterator<char>(file)), {});
    QVERIFY2(text.find("SCD0000101") == std::string::npos, text.c_str());
  }
};

QTEST_GUILESS_MAIN(RecentStudiesTest)
#include "RecentStudiesTest.moc"
