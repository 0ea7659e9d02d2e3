#include "LoopEncoder.h"

#include "AtomicFile.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/log.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <stdexcept>

namespace fs = std::filesystem;

namespace motiontf::render {

LoopFormat loopFormatFor(const fs::path& out) {
  std::string ext = out.extension().string();
  for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".mp4") return LoopFormat::Mp4;
  if (ext == ".webm") return LoopFormat::WebM;
  if (ext == ".apng") return LoopFormat::AnimatedPng;
  if (ext == ".dcm") return LoopFormat::DicomSecondaryCapture;
  if (ext.empty()) return LoopFormat::PngFrames;
  throw std::invalid_argument(out.string() + ": unknown format '" + ext +
                              "'; name the output *.mp4 (H.264), *.webm (VP9), *.apng (a browser loop), *.dcm (DICOM secondary capture) or a folder (PNG frames)");
}

const char* loopFormatName(LoopFormat f) {
  switch (f) {
    case LoopFormat::Mp4: return "MP4 (H.264, yuv420p)";
    case LoopFormat::WebM: return "WebM (VP9, yuv420p)";
    case LoopFormat::AnimatedPng: return "animated PNG";
    case LoopFormat::PngFrames: return "PNG frames";
    case LoopFormat::DicomSecondaryCapture: return "DICOM multi-frame true colour secondary capture";
  }
  return "?";
}

namespace {

std::string avError(int code) {
  if (code == AVERROR(ENOSPC)) return "the disk is full";
  if (code == AVERROR(EACCES) || code == AVERROR(EROFS)) return "the folder is not writable";
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(code, buf, sizeof buf);
  return buf;
}

} // namespace

struct LoopEncoder::State {
  fs::path out, tmp;
  LoopFormat format;
  int width = 0, height = 0, encW = 0, encH = 0;
  std::size_t frames = 0;
  bool finished = false;
  AVFormatContext* fmt = nullptr;
  AVCodecContext* codec = nullptr;
  AVStream* stream = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  SwsContext* sws = nullptr;
  std::vector<std::uint8_t> padded;

  void fail(const std::string& what, int code) const { throw std::runtime_error(out.string() + ": " + what + " (" + avError(code) + ")"); }

  void drain(bool flush) {
    for (;;) {
      const int r = avcodec_receive_packet(codec, packet);
      if (r == AVERROR(EAGAIN) || (flush && r == AVERROR_EOF)) return;
      if (r < 0) fail("encoding failed", r);
      if (format == LoopFormat::PngFrames) {
        char name[32];
        std::snprintf(name, sizeof name, "frame_%04lld.png", static_cast<long long>(packet->pts));
        std::ofstream f(tmp / name, std::ios::binary);
        f.write(reinterpret_cast<const char*>(packet->data), packet->size);
        if (!f.flush()) throw std::runtime_error(out.string() + ": " + (tmp / name).filename().string() + " could not be written (the disk may be full)");
      } else {
        av_packet_rescale_ts(packet, codec->time_base, stream->time_base);
        packet->stream_index = stream->index;
        const int w = av_interleaved_write_frame(fmt, packet);
        if (w < 0) fail("writing failed", w);
      }
      av_packet_unref(packet);
    }
  }

  ~State() {
    if (sws) sws_freeContext(sws);
    av_packet_free(&packet);
    av_frame_free(&frame);
    avcodec_free_context(&codec);
    if (fmt) {
      if (fmt->pb) avio_closep(&fmt->pb);
      avformat_free_context(fmt);
    }
    if (!finished && !tmp.empty()) {
      std::error_code ec;
      fs::remove_all(tmp, ec);
    }
  }
};

LoopEncoder::LoopEncoder(const fs::path& out, LoopFormat format, int width, int height, int fpsNum, int fpsDen) : st_(std::make_unique<State>()) {
  State& s = *st_;
  av_log_set_level(AV_LOG_ERROR);  // the encoders' statistics are not for our users; their errors are
  s.out = out, s.format = format, s.width = width, s.height = height;
  if (format == LoopFormat::DicomSecondaryCapture) throw std::invalid_argument("LoopEncoder: DICOM is written by dicom/SecondaryCapture.h");
  if (width < 1 || height < 1 || width > 16384 || height > 16384) throw std::invalid_argument(out.string() + ": the size must be 1 to 16384 pixels per side");
  if (fpsNum < 1 || fpsDen < 1) throw std::invalid_argument(out.string() + ": the frame rate must be positive");
  const bool yuv = format == LoopFormat::Mp4 || format == LoopFormat::WebM;
  s.encW = yuv ? (width + 1) / 2 * 2 : width;
  s.encH = yuv ? (height + 1) / 2 * 2 : height;
  std::error_code ec;
  if (format == LoopFormat::PngFrames && fs::exists(out, ec) && !(fs::is_directory(out, ec) && fs::is_empty(out, ec)))
    throw std::invalid_argument(out.string() + " already exists and is not an empty folder; choose a new folder for the PNG frames");
  removeAbandonedTemporaries(out);
  s.tmp = temporaryBeside(out);
  const char* codecName = format == LoopFormat::Mp4 ? "libx264" : format == LoopFormat::WebM ? "libvpx-vp9" : format == LoopFormat::AnimatedPng ? "apng" : "png";
  const AVCodec* codec = avcodec_find_encoder_by_name(codecName);
  if (!codec) throw std::runtime_error(out.string() + ": this FFmpeg has no " + codecName + " encoder (the codec is missing)");
  s.codec = avcodec_alloc_context3(codec);
  s.frame = av_frame_alloc();
  s.packet = av_packet_alloc();
  if (!s.codec || !s.frame || !s.packet) throw std::bad_alloc();
  s.codec->width = s.encW, s.codec->height = s.encH;
  s.codec->time_base = AVRational{fpsDen, fpsNum};
  s.codec->framerate = AVRational{fpsNum, fpsDen};
  s.codec->pix_fmt = yuv ? AV_PIX_FMT_YUV420P : AV_PIX_FMT_RGB24;
  s.codec->gop_size = 12;
  s.codec->thread_count = 0;  // as many as the machine has
  if (format == LoopFormat::Mp4) {
    av_opt_set(s.codec->priv_data, "preset", "medium", 0);
    av_opt_set(s.codec->priv_data, "crf", "18", 0);  // visually lossless for slides
  } else if (format == LoopFormat::WebM) {
    av_opt_set(s.codec->priv_data, "crf", "30", 0);
    av_opt_set_int(s.codec->priv_data, "row-mt", 1, 0);
    av_opt_set_int(s.codec->priv_data, "cpu-used", 4, 0);
    s.codec->bit_rate = 0;
  }
  if (format == LoopFormat::PngFrames) {
    fs::create_directories(s.tmp, ec);
    if (ec) throw std::runtime_error(out.string() + ": the folder could not be created (" + ec.message() + ")");
  } else {
    const char* muxer = format == LoopFormat::Mp4 ? "mp4" : format == LoopFormat::WebM ? "webm" : "apng";
    int r = avformat_alloc_output_context2(&s.fmt, nullptr, muxer, s.tmp.c_str());
    if (r < 0 || !s.fmt) s.fail("the container could not be set up", r);
    if (s.fmt->oformat->flags & AVFMT_GLOBALHEADER) s.codec->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    if (format == LoopFormat::AnimatedPng) av_opt_set_int(s.fmt->priv_data, "plays", 0, 0);  // loops for ever
    av_dict_set(&s.fmt->metadata, "title", "", 0);
  }
  s.codec->flags |= AV_CODEC_FLAG_BITEXACT;
  int r = avcodec_open2(s.codec, codec, nullptr);
  if (r < 0) s.fail(std::string("the ") + codecName + " encoder could not be opened", r);
  if (s.fmt) {
    s.stream = avformat_new_stream(s.fmt, nullptr);
    if (!s.stream) throw std::bad_alloc();
    s.stream->time_base = s.codec->time_base;
    s.stream->avg_frame_rate = s.codec->framerate;
    avcodec_parameters_from_context(s.stream->codecpar, s.codec);
    r = avio_open(&s.fmt->pb, s.tmp.c_str(), AVIO_FLAG_WRITE);
    if (r < 0) s.fail("the file could not be created", r);
    // No encoder name or other tags in the file: nothing but the pictures leaves.
    s.fmt->flags |= AVFMT_FLAG_BITEXACT;
    r = avformat_write_header(s.fmt, nullptr);
    if (r < 0) s.fail("the header could not be written", r);
  }
  s.frame->format = s.codec->pix_fmt, s.frame->width = s.encW, s.frame->height = s.encH;
  r = av_frame_get_buffer(s.frame, 0);
  if (r < 0) s.fail("no memory for a frame", r);
  if (yuv) {
    s.sws = sws_getContext(s.encW, s.encH, AV_PIX_FMT_RGB24, s.encW, s.encH, AV_PIX_FMT_YUV420P, SWS_BICUBIC | SWS_ACCURATE_RND | SWS_FULL_CHR_H_INT,
                           nullptr, nullptr, nullptr);
    if (!s.sws) throw std::runtime_error(out.string() + ": the colour conversion could not be set up");
  }
}

LoopEncoder::~LoopEncoder() = default;

void LoopEncoder::add(const std::vector<std::uint8_t>& rgb) {
  State& s = *st_;
  if (s.finished) throw std::logic_error("LoopEncoder::add after finish");
  if (rgb.size() != 3 * std::size_t(s.width) * std::size_t(s.height)) throw std::invalid_argument("LoopEncoder::add: the frame is not width x height x 3 bytes");
  const std::uint8_t* src = rgb.data();
  if (s.encW != s.width || s.encH != s.height) {  // pad with black
    s.padded.assign(3 * std::size_t(s.encW) * std::size_t(s.encH), 0);
    for (int y = 0; y < s.height; ++y) std::memcpy(s.padded.data() + 3 * std::size_t(y) * s.encW, src + 3 * std::size_t(y) * s.width, 3 * std::size_t(s.width));
    src = s.padded.data();
  }
  int r = av_frame_make_writable(s.frame);
  if (r < 0) s.fail("no memory for a frame", r);
  if (s.sws) {
    const std::uint8_t* planes[1] = {src};
    const int strides[1] = {3 * s.encW};
    sws_scale(s.sws, planes, strides, 0, s.encH, s.frame->data, s.frame->linesize);
  } else {
    for (int y = 0; y < s.encH; ++y) std::memcpy(s.frame->data[0] + std::size_t(y) * s.frame->linesize[0], src + 3 * std::size_t(y) * s.encW, 3 * std::size_t(s.encW));
  }
  s.frame->pts = std::int64_t(s.frames++);
  r = avcodec_send_frame(s.codec, s.frame);
  if (r < 0) s.fail("encoding failed", r);
  s.drain(false);
}

void LoopEncoder::finish() {
  State& s = *st_;
  if (s.finished) return;
  int r = avcodec_send_frame(s.codec, nullptr);
  if (r < 0) s.fail("encoding failed", r);
  s.drain(true);
  if (s.fmt) {
    r = av_write_trailer(s.fmt);
    if (r < 0) s.fail("the file could not be completed", r);
    r = avio_closep(&s.fmt->pb);
    if (r < 0) s.fail("the file could not be closed", r);
  }
  std::error_code ec;
  if (s.format == LoopFormat::PngFrames && fs::exists(s.out, ec)) fs::remove(s.out, ec);  // an empty folder (checked)
  fs::rename(s.tmp, s.out, ec);
  if (ec) throw std::runtime_error(s.out.string() + ": could not be written (" + ec.message() + ")");
  s.finished = true;
}

int LoopEncoder::encodedWidth() const { return st_->encW; }
int LoopEncoder::encodedHeight() const { return st_->encH; }
std::size_t LoopEncoder::frames() const { return st_->frames; }

} // namespace motiontf::render
