#pragma once
// Writes a loop of 8-bit RGB frames as a video, a browser loop or numbered
// PNG frames, with FFmpeg's libraries (libavformat, libavcodec, libswscale).
// Linked, not the `ffmpeg` program on a pipe: every failure comes back as a
// code we turn into one sentence (codec missing, disk full, folder not
// writable), there is no process to manage or kill, and one path serves
// every container.
//   .mp4   H.264 (libx264), yuv420p: plays in every player and slide tool
//   .webm  VP9 (libvpx-vp9), yuv420p
//   .apng  animated PNG (a browser plays it inline, looping), RGB
//   folder (no extension) PNG frames frame_0000.png ...
// Sizes that yuv420p cannot take (odd) are padded with black, never cropped.
// The file appears whole or not at all (written under a temporary name,
// renamed by finish()); without finish() nothing is left behind.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace motiontf::render {

enum class LoopFormat { Mp4, WebM, AnimatedPng, PngFrames, DicomSecondaryCapture };

// By the extension of `out` (a folder for PNG frames; .dcm is DICOM, written
// by dicom/SecondaryCapture.h). Throws std::invalid_argument naming the known ones.
LoopFormat loopFormatFor(const std::filesystem::path& out);
const char* loopFormatName(LoopFormat f);

class LoopEncoder {
public:
  // fpsNum / fpsDen frames per second (fractional rates allowed).
  LoopEncoder(const std::filesystem::path& out, LoopFormat format, int width, int height, int fpsNum, int fpsDen);
  ~LoopEncoder();  // without finish(): the temporary is removed
  LoopEncoder(const LoopEncoder&) = delete;
  LoopEncoder& operator=(const LoopEncoder&) = delete;

  // One frame, 3 bytes per pixel, top row first, width x height as constructed.
  void add(const std::vector<std::uint8_t>& rgb);
  void finish();
  int encodedWidth() const;   // after padding to even sizes (video)
  int encodedHeight() const;
  std::size_t frames() const;

private:
  struct State;
  std::unique_ptr<State> st_;
};

} // namespace motiontf::render
