#pragma once
// A QtTest main with one addition: `--exclude f,g` runs every test function
// of the object except those named. ctest runs a test binary's cases that
// need the shared data as entries of their own (which report a QSKIP as
// skipped, not passed) and the rest with them excluded, so that each case
// runs once and a missing data set is visible in ctest's summary.
#include <QMetaMethod>
#include <QObject>
#include <QStringList>
#include <QtTest/QtTest>

#include <cstring>
#include <string>
#include <vector>

namespace motiontf::test {

inline int runQtTests(QObject& tests, int argc, char** argv) {
  std::vector<std::string> args;
  QStringList excluded;
  for (int i = 0; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--exclude") && i + 1 < argc) excluded = QString(argv[++i]).split(',', Qt::SkipEmptyParts);
    else args.emplace_back(argv[i]);
  }
  if (!excluded.isEmpty()) {
    // The test functions: private slots other than QtTest's fixtures.
    const QMetaObject* mo = tests.metaObject();
    for (int m = mo->methodOffset(); m < mo->methodCount(); ++m) {
      const QMetaMethod method = mo->method(m);
      const QString name = QString::fromLatin1(method.name());
      if (method.methodType() != QMetaMethod::Slot || method.access() != QMetaMethod::Private || method.parameterCount() != 0) continue;
      if (name == "initTestCase" || name == "cleanupTestCase" || name == "init" || name == "cleanup" || name.endsWith("_data") ||
          excluded.contains(name))
        continue;
      args.push_back(name.toStdString());
    }
  }
  std::vector<char*> out;
  for (auto& a : args) out.push_back(a.data());
  return QTest::qExec(&tests, int(out.size()), out.data());
}

} // namespace motiontf::test
