#include "LoopExport.h"

#include "AtomicFile.h"
#include "CineLayout.h"
#include "SecondaryCapture.h"

#include <QFont>
#include <QFontMetrics>
#include <QImage>
#include <QLinearGradient>
#include <QPainter>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <stdexcept>

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace motiontf::gui {

void LoopOptions::validate() const {
  auto bad = [](const std::string& w) { throw std::invalid_argument("export: " + w); };
  if (tiles.size() != 1 && tiles.size() != 2 && tiles.size() != 4) bad("give 1, 2 or 4 designs (side by side, or 2 x 2)");
  if (width < 16 || height < 16 || width > 7680 || height > 4320) bad("the size must be 16 x 16 to 7680 x 4320 pixels");
  if (beats < 1 || beats > 100) bad("beats must be 1 to 100");
  if (!(fps == 0 || (fps >= 0.1 && fps <= 240))) bad("the frame rate must be 0.1 to 240 frames per second (or 0, real time)");
  if (!(slowdown > 0 && slowdown <= 100)) bad("the slow-down factor must be in (0, 100]");
  compose.validate();
}

namespace {

// Frames per second of the cycle played in real time: the R-R interval over
// the phases (the trigger times' span when the R-R interval is unknown).
double realTimeFps(const Cine4D& cine) {
  const double T = double(cine.geometry().size[3]);
  double rr = cine.rrIntervalMs;
  const auto& t = cine.triggerTimesMs;
  if (!(rr > 0) && t.size() > 1 && t.back() > t.front()) rr = (t.back() - t.front()) * T / (T - 1);
  return rr > 0 ? 1000.0 * T / rr : 25.0;
}

// The R-R interval in ms: the study's, else the cycle played in real time.
double rrIntervalMs(const Cine4D& cine) {
  return cine.rrIntervalMs > 0 ? cine.rrIntervalMs : 1000.0 * double(cine.geometry().size[3]) / realTimeFps(cine);
}

// A rate as a fraction (1/1000 frame per second is precise enough for any player).
std::pair<int, int> rational(double fps) {
  int num = int(std::lround(fps * 1000)), den = 1000;
  const int g = std::gcd(num, den);
  return {num / g, den / g};
}

// A ruler length that fits a quarter of the tile: 1, 2 or 5 times a power of ten mm.
double niceLength(double maxMm) {
  double best = 1;
  for (double p = 0.1; p <= 1000; p *= 10)
    for (double k : {1.0, 2.0, 5.0})
      if (k * p <= maxMm) best = k * p;
  return best;
}

void annotate(QImage& tile, const LoopTile& t, const LoopAnnotations& a, const render::Camera& cam, const render::VolumeGrid& grid, std::size_t phase,
              std::size_t phases, double triggerMs, const std::string& label) {
  if (!a.any()) return;
  QPainter p(&tile);
  p.setRenderHint(QPainter::Antialiasing);
  p.setRenderHint(QPainter::TextAntialiasing);
  const int px = std::max(10, tile.height() / 36), margin = px / 2;
  QFont font("DejaVu Sans");
  font.setPixelSize(px);
  p.setFont(font);
  p.setPen(Qt::white);
  const QRect area = tile.rect().adjusted(margin, margin, -margin, -margin);
  QStringList top;
  if (a.design) {
    top << QString::fromStdString(t.design.name);
    top << QString("colour %1   opacity %2").arg(QString::fromStdString(t.design.colour.text()), QString::fromStdString(t.design.opacity.text()));
  }
  if (a.phase) top << QString("phase %1 / %2   %3 ms").arg(phase + 1).arg(phases).arg(triggerMs, 0, 'f', 0);
  p.drawText(area, Qt::AlignLeft | Qt::AlignTop, top.join("\n"));
  if (a.colourBar) {
    // The design's colour map over [0, 1], bottom to top, titled with what drives it.
    const int w = std::max(8, tile.width() / 40), h = tile.height() * 2 / 5;
    const QRect bar(tile.width() - margin - w, (tile.height() - h) / 2, w, h);
    QLinearGradient g(bar.bottomLeft(), bar.topLeft());
    for (int k = 0; k <= 16; ++k) {
      const auto c = t.design.colourMap.at(k / 16.0);
      g.setColorAt(k / 16.0, QColor::fromRgbF(std::clamp(c[0], 0.0, 1.0), std::clamp(c[1], 0.0, 1.0), std::clamp(c[2], 0.0, 1.0)));
    }
    p.fillRect(bar, g);
    p.drawRect(bar);
    const QString title = QString::fromStdString(t.design.colour.text());
    const int tw = p.fontMetrics().horizontalAdvance(title);
    p.drawText(QPoint(std::max(margin, bar.right() - tw), bar.top() - margin), title);
    p.drawText(QPoint(bar.left() - p.fontMetrics().horizontalAdvance("1") - margin / 2, bar.top() + px), "1");
    p.drawText(QPoint(bar.left() - p.fontMetrics().horizontalAdvance("0") - margin / 2, bar.bottom()), "0");
  }
  // The footer: the label at the left, the note centred, the mark at the
  // right, on one line where they fit side by side; where they would
  // overlap (a narrow tile, a long note), the note and then the mark each
  // take a line of their own above it, and the scale bar sits above those.
  const QFontMetrics fm = p.fontMetrics();
  const QString labelText = a.label ? QString::fromStdString(label) : QString(), note = QString::fromStdString(a.note).simplified(),
                markText = a.researchMark ? QString("RESEARCH USE ONLY") : QString();
  const int gap = px, width = area.width(), wl = fm.horizontalAdvance(labelText), wn = fm.horizontalAdvance(note), wm = fm.horizontalAdvance(markText);
  const bool markBeside = markText.isEmpty() || labelText.isEmpty() || wl + gap + wm <= width;
  const int halfFree = (width - wn) / 2;
  const bool noteBeside = note.isEmpty() || (markBeside && halfFree >= (labelText.isEmpty() ? 0 : wl + gap) && halfFree >= (markText.isEmpty() ? 0 : wm + gap));
  int rows = 0;
  auto row = [&](int r) { return area.adjusted(0, 0, 0, -r * fm.lineSpacing()); };
  if (!labelText.isEmpty()) p.drawText(row(0), Qt::AlignLeft | Qt::AlignBottom, labelText);
  if (!markText.isEmpty()) {
    const int r = markBeside ? 0 : ++rows;
    p.drawText(row(r), Qt::AlignRight | Qt::AlignBottom, markText);
  }
  if (!note.isEmpty()) {
    const int r = noteBeside ? 0 : ++rows;
    p.drawText(row(r), Qt::AlignHCenter | Qt::AlignBottom, fm.elidedText(note, Qt::ElideRight, width));
  }
  const int lineY = tile.height() - margin - rows * fm.lineSpacing();
  if (a.scaleBar) {
    // A real ruler: its length is true at the focal plane (the grid's centre).
    const double ppm = render::pixelsPerMm(cam, render::gridCentre(grid));
    if (std::isfinite(ppm) && ppm > 0) {
      const double mm = niceLength(0.25 * tile.width() / ppm);
      const int len = int(std::lround(mm * ppm)), y = lineY - 2 * px - margin;
      p.drawLine(margin, y, margin + len, y);
      p.drawLine(margin, y - px / 3, margin, y + px / 3);
      p.drawLine(margin + len, y - px / 3, margin + len, y + px / 3);
      p.drawText(QPoint(margin, y - px / 2), QString("%1 mm").arg(mm, 0, 'g', 3));
    }
  }
}

} // namespace

// In one sentence: a loop too large for
// one DICOM object, and a loop whose frames would take more memory than a
// study may here. Each tile keeps its cycle's buffers until every phase is
// composed: per phase and pixel, the colour, motion and opacity buffers and
// their reverse for the chain of flow (2 x 32 bytes) and the composed image
// (3); a DICOM loop keeps every frame of the sheet too (3 bytes a pixel).
void refuseLoopThatCannotFit(const LoopOptions& o, std::size_t phases, const fs::path& out) {
  o.validate();
  const render::LoopFormat format = render::loopFormatFor(out);
  const int cols = o.tiles.size() == 1 ? 1 : 2, rows = o.tiles.size() == 4 ? 2 : 1;
  const int tileW = o.width / cols, tileH = o.height / rows;
  const std::size_t total = phases * std::size_t(o.beats);
  const double gib = double(std::uint64_t(1) << 30);
  const std::uint64_t sheet = 3ull * std::uint64_t(o.width) * std::uint64_t(o.height);
  const bool dicom = format == render::LoopFormat::DicomSecondaryCapture;
  if (dicom && (o.fps > 0 || o.slowdown != 1))
    throw std::invalid_argument(out.string() + ": a DICOM loop keeps the acquisition's own frame times; a frame rate or slow-down is for video and PNG loops");
  if (dicom && sheet * total > 0xFFFFFFF0ull) {
    char b[300];
    std::snprintf(b, sizeof b, "%s: %zu frames of %d x %d are %.1f GiB, too large for one DICOM object (4 GiB); use fewer beats or a smaller size",
                  out.c_str(), total, o.width, o.height, double(sheet * total) / gib);
    throw std::invalid_argument(b);
  }
  const std::uint64_t frames = std::uint64_t(o.tiles.size()) * phases * std::uint64_t(tileW) * std::uint64_t(tileH) * (2 * 32 + 3);
  const std::uint64_t need = frames + (dicom ? sheet * total : 0);
  const dicom::MemoryLimit limit = dicom::studyMemoryLimit();
  if (limit.bytes && need > limit.bytes) {
    char b[400];
    std::snprintf(b, sizeof b, "%s: a %d x %d loop of %zu phases needs about %.1f GiB for its frames, more than the %.1f GiB a study may take here (%s); choose a smaller size",
                  out.c_str(), o.width, o.height, phases, double(need) / gib, double(limit.bytes) / gib, limit.why.c_str());
    throw std::invalid_argument(b);
  }
}

namespace {

// The loop's sheets: each tile's composed frame from its own pipeline,
// annotated, at its place in the sheet.
class Sheets {
public:
  Sheets(std::shared_ptr<render::StudyInputs> study, const LoopOptions& o) : study_(std::move(study)), o_(o) {
    for (const auto& t : o.tiles)
      if (t.design.usesMotion() && !study_->motion())
        throw std::invalid_argument("export: the design '" + t.design.name + "' reads motion (mu, gmu or ev), but no motion was computed for this study");
    const int cols = o.tiles.size() == 1 ? 1 : 2, rows = o.tiles.size() == 4 ? 2 : 1;
    tileW_ = o.width / cols, tileH_ = o.height / rows;
    for (const auto& t : o.tiles) {
      pipelines_.push_back(std::make_unique<render::FramePipeline>(study_, Backend::Auto, o.compose));
      views_.push_back({t.design,
                        t.camera ? render::resizedCamera(*t.camera, tileW_, tileH_) : render::orbitCamera(study_->grid(), tileW_, tileH_, t.azimuthDeg, t.elevationDeg),
                        {}});
    }
  }

  // The sheet at phase t of the cycle; the time the pipelines took is added to castSeconds.
  QImage at(std::size_t t, double rr, double& castSeconds) {
    const Cine4D& cine = study_->cine();
    const std::size_t T = study_->phases();
    QImage sheet(o_.width, o_.height, QImage::Format_RGB888);
    sheet.fill(Qt::black);
    QPainter paint(&sheet);
    for (std::size_t i = 0; i < o_.tiles.size(); ++i) {
      const std::size_t phase = (t + std::size_t((o_.tiles[i].phaseOffset % int(T) + int(T)) % int(T))) % T;
      const auto c0 = Clock::now();
      const render::ComposedFrame f = pipelines_[i]->frame(views_[i], phase);
      castSeconds += std::chrono::duration<double>(Clock::now() - c0).count();
      QImage tile = QImage(f.rgb.data(), f.width, f.height, 3 * f.width, QImage::Format_RGB888).copy();
      const double trigger = cine.triggerTimesMs.size() == T ? cine.triggerTimesMs[phase] : double(phase) * rr / double(T);
      annotate(tile, o_.tiles[i], o_.annotations, views_[i].camera, study_->grid(), phase, T, trigger, cine.studyLabel);
      paint.drawImage(int(i % 2) * tileW_, int(i / 2) * tileH_, tile);
    }
    return sheet;
  }

  std::string fallbackReason() const {
    for (const auto& p : pipelines_)
      if (!p->fallbackReason().empty()) return p->fallbackReason();
    return {};
  }

private:
  std::shared_ptr<render::StudyInputs> study_;
  const LoopOptions& o_;
  int tileW_ = 0, tileH_ = 0;
  std::vector<std::unique_ptr<render::FramePipeline>> pipelines_;
  std::vector<render::View> views_;
};

} // namespace

LoopResult exportLoop(std::shared_ptr<render::StudyInputs> study, const LoopOptions& o, const fs::path& out, Progress& progress) {
  const auto t0 = Clock::now();
  o.validate();
  LoopResult res;
  res.format = render::loopFormatFor(out);
  const Cine4D& cine = study->cine();
  const std::size_t T = study->phases();
  const std::size_t total = T * std::size_t(o.beats);
  refuseLoopThatCannotFit(o, T, out);  // before any frame is made
  Sheets sheets(study, o);
  const double realFps = realTimeFps(cine);
  res.fps = o.fps > 0 ? o.fps : realFps / o.slowdown;
  // At most 240 frames per second: a loop asked to play faster than real
  // time past it is refused; real time past it (many phases to a short
  // beat) plays at 240, slower than real time, which the result's rate says.
  if (res.fps > 240 && o.slowdown < 1) {
    char b[220];
    std::snprintf(b, sizeof b, "export: this study sped up %g times plays at %.0f frames per second, past the 240 a loop may have; slow it down less", 1 / o.slowdown,
                  res.fps);
    throw std::invalid_argument(b);
  }
  res.fps = std::min(res.fps, 240.0);
  const auto [num, den] = rational(res.fps);
  res.fps = double(num) / den;
  std::unique_ptr<render::LoopEncoder> encoder;
  if (res.format != render::LoopFormat::DicomSecondaryCapture) encoder = std::make_unique<render::LoopEncoder>(out, res.format, o.width, o.height, num, den);
  std::vector<std::vector<std::uint8_t>> kept;  // DICOM: the whole loop in one object
  std::vector<double> frameTimes;
  const double rr = rrIntervalMs(cine);
  double castSeconds = 0;
  for (std::size_t k = 0; k < total; ++k) {
    progress.checkCancelled();
    const std::size_t t = k % T, beat = k / T;
    const QImage sheet = sheets.at(t, rr, castSeconds);
    std::vector<std::uint8_t> rgb(3 * std::size_t(o.width) * std::size_t(o.height));
    for (int y = 0; y < o.height; ++y) std::memcpy(rgb.data() + 3 * std::size_t(y) * std::size_t(o.width), sheet.constScanLine(y), 3 * std::size_t(o.width));
    if (encoder) {
      encoder->add(rgb);
    } else {
      kept.push_back(std::move(rgb));
      // Frame times from the real trigger times, beat after beat.
      const double trigger = cine.triggerTimesMs.size() == T ? cine.triggerTimesMs[t] - cine.triggerTimesMs[0] : double(t) * rr / double(T);
      frameTimes.push_back(double(beat) * rr + trigger);
    }
    progress.report(double(k + 1) / double(total + 1), "frame " + std::to_string(k + 1) + " of " + std::to_string(total));
  }
  progress.checkCancelled();
  if (encoder) {
    encoder->finish();
    res.width = encoder->encodedWidth(), res.height = encoder->encodedHeight();
  } else {
    dicom::SecondaryCaptureInfo info;
    info.pseudonym = cine.studyLabel;
    std::string designs;
    for (const auto& t : o.tiles) designs += (designs.empty() ? "" : " | ") + t.design.name;
    info.seriesDescription = "motiontf loop: " + designs;
    info.frameTimesMs = frameTimes;
    info.burnedInAnnotation = o.annotations.any();
    dicom::writeSecondaryCapture(kept, o.width, o.height, info, out);
    res.width = o.width, res.height = o.height;
  }
  progress.report(1.0, "written");
  res.frames = total;
  res.castSeconds = castSeconds;
  res.fallbackReason = sheets.fallbackReason();
  res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return res;
}

LoopResult exportStill(std::shared_ptr<render::StudyInputs> study, const LoopOptions& o, std::size_t phase, const fs::path& out) {
  const auto t0 = Clock::now();
  o.validate();
  const std::size_t T = study->phases();
  if (phase >= T) throw std::invalid_argument("export: phase " + std::to_string(phase) + " is past the study's " + std::to_string(T) + " phases");
  const double rr = rrIntervalMs(study->cine());
  LoopResult res;
  res.format = render::LoopFormat::PngFrames;
  Sheets sheets(std::move(study), o);
  const QImage sheet = sheets.at(phase, rr, res.castSeconds);
  writeFileAtomically(out, [&](const fs::path& p) { return sheet.save(QString::fromStdString(p.string()), "PNG"); });
  res.frames = 1, res.width = o.width, res.height = o.height;
  res.fallbackReason = sheets.fallbackReason();
  res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return res;
}

} // namespace motiontf::gui
