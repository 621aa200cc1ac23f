// SequenceWriter: Matroska (FFV1 / MJPEG pass-through) + CSV timestamps +
// JSON-lines ground truth, each append-only and fdatasync()ed at a fixed cadence.
#include "facestream/replay/sequence_writer.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

extern "C" {
#include <libavutil/opt.h>
}

#include "av_support.h"
#include "facestream/core/error.h"
#include "facestream/core/jpeg_header.h"
#include "timestamps_file.h"

namespace facestream {
namespace {

using Clock = std::chrono::steady_clock;

// An append-only file on a raw descriptor: bytes are buffered in memory and
// written + fdatasync()ed by flush(), so after a crash the file ends at a
// flush boundary (or inside the write in flight, which the readers tolerate).
class DurableFile {
 public:
  explicit DurableFile(std::filesystem::path path) : path_(std::move(path)) {
    fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd_ < 0) fail(ErrorCode::kIo, "cannot create '{}': {}", path_.string(), std::strerror(errno));
  }
  ~DurableFile() {
    if (fd_ >= 0) ::close(fd_);
  }
  DurableFile(const DurableFile&) = delete;
  DurableFile& operator=(const DurableFile&) = delete;

  int fd() const { return fd_; }
  const std::filesystem::path& path() const { return path_; }

  void append(std::string_view text) { pending_ += text; }

  // Writes `size` bytes at the current offset (used by the Matroska AVIO).
  void write_now(const std::uint8_t* data, std::size_t size) {
    while (size > 0) {
      const ssize_t n = ::write(fd_, data, size);
      if (n < 0) {
        if (errno == EINTR) continue;
        fail(ErrorCode::kIo, "cannot write '{}': {}", path_.string(), std::strerror(errno));
      }
      data += n;
      size -= static_cast<std::size_t>(n);
    }
  }

  void flush() {
    if (!pending_.empty()) {
      write_now(reinterpret_cast<const std::uint8_t*>(pending_.data()), pending_.size());
      pending_.clear();
    }
    sync();
  }

  void sync() {
    if (::fdatasync(fd_) != 0 && errno != EINVAL)  // EINVAL: a file system without sync (tmpfs): nothing to do
      fail(ErrorCode::kIo, "cannot sync '{}': {}", path_.string(), std::strerror(errno));
  }

  void close() {
    if (fd_ < 0) return;
    flush();
    const int fd = fd_;
    fd_ = -1;
    if (::close(fd) != 0) fail(ErrorCode::kIo, "cannot close '{}': {}", path_.string(), std::strerror(errno));
  }

 private:
  std::filesystem::path path_;
  int fd_ = -1;
  std::string pending_;
};

// AVIO callbacks on a DurableFile. Exceptions must not cross the C code, so
// failures are stored and rethrown by the caller.
struct AvioSink {
  DurableFile* file = nullptr;
  std::string error;
};

int avio_write(void* opaque, std::uint8_t* data, int size) {
  auto* sink = static_cast<AvioSink*>(opaque);
  try {
    sink->file->write_now(data, static_cast<std::size_t>(size));
    return size;
  } catch (const std::exception& e) {
    sink->error = e.what();
    return AVERROR(EIO);
  }
}

std::int64_t avio_seek(void* opaque, std::int64_t offset, int whence) {
  auto* sink = static_cast<AvioSink*>(opaque);
  const int fd = sink->file->fd();
  if (whence & AVSEEK_SIZE) {
    const off_t here = ::lseek(fd, 0, SEEK_CUR);
    const off_t end = ::lseek(fd, 0, SEEK_END);
    ::lseek(fd, here, SEEK_SET);
    return end;
  }
  whence &= ~AVSEEK_FORCE;
  const off_t result = ::lseek(fd, offset, whence);
  return result < 0 ? AVERROR(errno) : result;
}

}  // namespace

// One camera: its Matroska muxer (+ FFV1 encoder unless MJPEG) and its
// timestamp file.
struct CameraStreamWriter {
  CameraStreamWriter(SequenceCamera cam, const std::filesystem::path& video_path,
                     const std::filesystem::path& timestamps_path)
      : camera(std::move(cam)), video(video_path), timestamps(timestamps_path) {}
  CameraStreamWriter(const CameraStreamWriter&) = delete;
  CameraStreamWriter& operator=(const CameraStreamWriter&) = delete;

  SequenceCamera camera;
  DurableFile video;
  AvioSink sink;
  AVFormatContext* muxer = nullptr;
  AVStream* stream = nullptr;
  av::CodecPtr encoder;
  bool utvideo = false;  // bgr24 as UT Video (planar GBR) instead of FFV1 (packed BGR0)
  av::FramePtr frame;
  av::PacketPtr packet;
  DurableFile timestamps;
  std::uint64_t frames = 0;
  std::optional<std::int64_t> first_capture_ns;
  std::int64_t last_capture_ns = 0;
  std::int64_t last_pts_ms = -1;
  bool header_written = false;
  bool closed = false;

  void check(int ret, std::string_view what) {
    if (ret >= 0) return;
    if (!sink.error.empty()) fail(ErrorCode::kIo, "{}", sink.error);
    fail(ErrorCode::kIo, "'{}': {}: {}", video.path().string(), what, av::error_text(ret));
  }

  ~CameraStreamWriter() {
    if (muxer) {
      if (muxer->pb) {
        av_freep(&muxer->pb->buffer);
        avio_context_free(&muxer->pb);
      }
      avformat_free_context(muxer);
    }
  }
};

struct SequenceWriter::Impl {
  std::filesystem::path directory;
  SequenceDescription description;
  Config config;
  std::vector<std::unique_ptr<CameraStreamWriter>> cameras;
  std::optional<DurableFile> ground_truth;
  std::optional<std::uint64_t> last_truth_frame;
  Clock::time_point last_flush = Clock::now();
  bool closed = false;

  void open_camera(const SequenceCamera& cam);
  void write_packet(CameraStreamWriter& w, AVPacket* packet, std::int64_t capture_ns);
  void append_timestamp(CameraStreamWriter& w, std::int64_t capture_ns, std::uint64_t device_sequence,
                        std::uint32_t flags);
  void check_order(const CameraStreamWriter& w, std::size_t camera, std::int64_t capture_ns) const;
  void maybe_flush();
  void flush_all();
  void close_all();
};

void SequenceWriter::Impl::open_camera(const SequenceCamera& cam) {
  auto w = std::make_unique<CameraStreamWriter>(cam, directory / cam.video_file, directory / cam.timestamps_file);
  w->timestamps.append(timestamps_file::kHeaderLine);
  w->timestamps.append("\n");
  w->sink.file = &w->video;

  w->check(avformat_alloc_output_context2(&w->muxer, nullptr, "matroska", nullptr), "cannot create a Matroska muxer");
  constexpr int kAvioBufferBytes = 1 << 16;
  auto* buffer = static_cast<std::uint8_t*>(av_malloc(kAvioBufferBytes));
  w->muxer->pb = avio_alloc_context(buffer, kAvioBufferBytes, 1, &w->sink, nullptr, &avio_write, &avio_seek);
  if (!w->muxer->pb) {
    av_free(buffer);
    fail(ErrorCode::kIo, "'{}': out of memory for the muxer's I/O buffer", w->video.path().string());
  }
  w->muxer->flags |= AVFMT_FLAG_CUSTOM_IO | AVFMT_FLAG_FLUSH_PACKETS;
  w->stream = avformat_new_stream(w->muxer, nullptr);
  w->stream->time_base = AVRational{1, 1000};
  av_dict_set(&w->stream->metadata, "title", cam.camera.id.c_str(), 0);

  if (cam.pixel_format == PixelFormat::kMjpeg) {
    AVCodecParameters* par = w->stream->codecpar;
    par->codec_type = AVMEDIA_TYPE_VIDEO;
    par->codec_id = AV_CODEC_ID_MJPEG;
    par->width = cam.camera.width;
    par->height = cam.camera.height;
  } else {
    w->utvideo = cam.pixel_format == PixelFormat::kBgr24 && config.lossless_codec == Config::LosslessCodec::kUtVideo;
    const char* name = w->utvideo ? "UT Video" : "FFV1";
    const AVCodec* codec = avcodec_find_encoder(w->utvideo ? AV_CODEC_ID_UTVIDEO : AV_CODEC_ID_FFV1);
    if (!codec) fail(ErrorCode::kIo, "this libavcodec has no {} encoder (needed for '{}')", name, w->video.path().string());
    w->encoder.reset(avcodec_alloc_context3(codec));
    AVCodecContext* enc = w->encoder.get();
    enc->width = cam.camera.width;
    enc->height = cam.camera.height;
    enc->pix_fmt = w->utvideo ? AV_PIX_FMT_GBRP : cam.pixel_format == PixelFormat::kBgr24 ? AV_PIX_FMT_BGR0 : AV_PIX_FMT_GRAY8;
    enc->time_base = AVRational{1, 1000};
    enc->framerate = av_d2q(cam.fps, 100000);
    enc->gop_size = 1;  // every frame a key frame, so any frame decodes on its own after a crash
    enc->thread_count = config.encoder_threads;
    if (w->utvideo) {
      // Left prediction: the cheapest to decode (median costs 1.7× more for
      // 0.1 % smaller files on the rig's frames); both codecs are intra-only.
      av_opt_set(enc->priv_data, "pred", "left", 0);
    } else {
      // FFV1 version 3 with a CRC per slice, so a damaged frame is detected
      // rather than decoded into garbage.
      enc->level = 3;
      enc->slices = config.ffv1_slices;
      av_opt_set_int(enc->priv_data, "slicecrc", 1, 0);
      av_opt_set_int(enc->priv_data, "coder", config.ffv1_coder == Config::Ffv1Coder::kRange ? 1 : 0, 0);
      av_opt_set_int(enc->priv_data, "context", 0, 0);  // small context model: faster, frames still independent
    }
    if (w->muxer->oformat->flags & AVFMT_GLOBALHEADER) enc->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    w->check(avcodec_open2(enc, codec, nullptr), fmt::format("cannot open the {} encoder", name));
    w->check(avcodec_parameters_from_context(w->stream->codecpar, enc), "cannot configure the video track");
    w->frame.reset(av_frame_alloc());
    w->frame->format = enc->pix_fmt;
    w->frame->width = enc->width;
    w->frame->height = enc->height;
    w->check(av_frame_get_buffer(w->frame.get(), 0), "cannot allocate a frame");
  }
  w->packet.reset(av_packet_alloc());
  // Clusters end at every flush (write_packet(NULL)); the limits only bound
  // them between flushes when flush_interval_ms is large.
  AVDictionary* options = nullptr;
  av_dict_set_int(&options, "cluster_time_limit", std::max(config.flush_interval_ms, 1), 0);
  av_dict_set_int(&options, "cluster_size_limit", 8 << 20, 0);
  const int ret = avformat_write_header(w->muxer, &options);
  av_dict_free(&options);
  w->check(ret, "cannot write the Matroska header");
  w->header_written = true;
  cameras.push_back(std::move(w));
}

void SequenceWriter::Impl::check_order(const CameraStreamWriter& w, std::size_t camera, std::int64_t capture_ns) const {
  if (closed) precondition_failed("SequenceWriter: write after close()");
  if (capture_ns < 0 || capture_ns > kMaxCaptureTimeNs)
    precondition_failed("SequenceWriter: camera {} ('{}') frame {}: capture_time_ns {} is outside [0, {}]", camera,
                        w.camera.camera.id, w.frames, capture_ns, kMaxCaptureTimeNs);
  if (w.frames > 0 && capture_ns <= w.last_capture_ns)
    precondition_failed("SequenceWriter: camera {} ('{}') frame {}: capture_time_ns {} is not after the previous {}",
                        camera, w.camera.camera.id, w.frames, capture_ns, w.last_capture_ns);
}

void SequenceWriter::Impl::write_packet(CameraStreamWriter& w, AVPacket* packet, std::int64_t capture_ns) {
  if (!w.first_capture_ns) w.first_capture_ns = capture_ns;
  // Matroska stores millisecond timestamps; the exact nanoseconds live in
  // the timestamp file. Keep pts strictly increasing even for > 1 kHz input.
  std::int64_t pts_ms = (capture_ns - *w.first_capture_ns + 500'000) / 1'000'000;
  if (pts_ms <= w.last_pts_ms) pts_ms = w.last_pts_ms + 1;
  w.last_pts_ms = pts_ms;
  packet->pts = packet->dts = av_rescale_q(pts_ms, AVRational{1, 1000}, w.stream->time_base);
  packet->duration = av_rescale_q(static_cast<std::int64_t>(1000.0 / w.camera.fps + 0.5), AVRational{1, 1000},
                                  w.stream->time_base);
  packet->stream_index = w.stream->index;
  packet->flags |= AV_PKT_FLAG_KEY;
  w.check(av_write_frame(w.muxer, packet), "cannot write a frame");
}

void SequenceWriter::Impl::append_timestamp(CameraStreamWriter& w, std::int64_t capture_ns,
                                            std::uint64_t device_sequence, std::uint32_t flags) {
  w.timestamps.append(timestamps_file::format_record({w.frames, capture_ns, device_sequence, flags}));
  w.last_capture_ns = capture_ns;
  ++w.frames;
}

void SequenceWriter::Impl::maybe_flush() {
  const auto now = Clock::now();
  if (now - last_flush >= std::chrono::milliseconds(config.flush_interval_ms)) flush_all();
}

void SequenceWriter::Impl::flush_all() {
  for (auto& w : cameras) {
    if (w->closed) continue;
    // A NULL packet makes the Matroska muxer close its cluster and hand the
    // bytes to our AVIO; avio_flush pushes them to the file descriptor.
    w->check(av_write_frame(w->muxer, nullptr), "cannot flush the Matroska cluster");
    avio_flush(w->muxer->pb);
    if (!w->sink.error.empty()) fail(ErrorCode::kIo, "{}", w->sink.error);
    w->video.sync();
    w->timestamps.flush();
  }
  if (ground_truth) ground_truth->flush();
  last_flush = Clock::now();
}

void SequenceWriter::Impl::close_all() {
  if (closed) return;
  closed = true;
  for (auto& w : cameras) {
    if (w->closed) continue;
    w->closed = true;
    if (w->encoder) {
      // FFV1 has no delay, but drain the encoder per the API contract.
      w->check(avcodec_send_frame(w->encoder.get(), nullptr), "cannot drain the encoder");
      while (avcodec_receive_packet(w->encoder.get(), w->packet.get()) >= 0) {
        write_packet(*w, w->packet.get(), w->last_capture_ns);
        av_packet_unref(w->packet.get());
      }
    }
    if (w->frames > 0) {
      w->check(av_write_trailer(w->muxer), "cannot finish the Matroska file");
    } else {
      // libavformat 59's trailer for a track without packets rewrites the
      // SeekHead with a Void of the wrong size, which its own demuxer then
      // rejects. A header-only file (what a crash before the first frame
      // leaves) reads fine as zero frames, so leave it like that.
      w->check(av_write_frame(w->muxer, nullptr), "cannot flush the Matroska header");
    }
    avio_flush(w->muxer->pb);
    w->video.close();
    w->timestamps.append(timestamps_file::format_end_marker(w->frames));
    w->timestamps.close();
  }
  if (ground_truth) ground_truth->close();
}

SequenceWriter::SequenceWriter(const std::filesystem::path& directory, const SequenceDescription& description)
    : SequenceWriter(directory, description, Config{}) {}

SequenceWriter::SequenceWriter(const std::filesystem::path& directory, const SequenceDescription& description,
                               const Config& config)
    : impl_(std::make_unique<Impl>()) {
  av::capture_log();
  if (description.cameras.empty()) precondition_failed("SequenceWriter: the description has no cameras");
  if (config.flush_interval_ms < 0 || config.flush_interval_ms > 60'000)
    precondition_failed("SequenceWriter: flush_interval_ms must be in [0, 60000], got {}", config.flush_interval_ms);
  if (config.ffv1_slices < 1 || config.ffv1_slices > 64)
    precondition_failed("SequenceWriter: ffv1_slices must be in [1, 64], got {}", config.ffv1_slices);
  if (config.encoder_threads < 1 || config.encoder_threads > 64)
    precondition_failed("SequenceWriter: encoder_threads must be in [1, 64], got {}", config.encoder_threads);
  std::set<std::string, std::less<>> ids;
  SequenceDescription desc = description;
  for (SequenceCamera& cam : desc.cameras) {
    if (cam.camera.width <= 0 || cam.camera.height <= 0 || cam.camera.width % 2 || cam.camera.height % 2)
      precondition_failed("SequenceWriter: camera '{}' size {}x{} must be positive and even", cam.camera.id,
                          cam.camera.width, cam.camera.height);
    if (!(cam.fps > 0)) precondition_failed("SequenceWriter: camera '{}' fps must be > 0", cam.camera.id);
    if (!ids.insert(cam.camera.id).second)
      precondition_failed("SequenceWriter: duplicate camera id '{}'", cam.camera.id);
    if (cam.video_file.empty()) cam.video_file = cam.camera.id + ".mkv";
    if (cam.timestamps_file.empty()) cam.timestamps_file = cam.camera.id + ".timestamps.csv";
  }
  // Validate by the reader's own rules: what we write must be readable.
  parse_sequence_yaml(ConfigNode::parse(sequence_to_yaml(desc), "sequence.yaml (to be written)"));

  std::error_code ec;
  if (std::filesystem::exists(directory, ec) && !std::filesystem::is_empty(directory, ec))
    precondition_failed("SequenceWriter: '{}' exists and is not empty", directory.string());
  std::filesystem::create_directories(directory, ec);
  if (ec) fail(ErrorCode::kIo, "cannot create '{}': {}", directory.string(), ec.message());

  impl_->directory = directory;
  impl_->description = desc;
  impl_->config = config;
  {
    // sequence.yaml appears atomically (temp file, fdatasync, rename) before
    // any frame, so a reader never sees half a description.
    const std::filesystem::path tmp = directory / (std::string(kSequenceFileName) + ".tmp");
    DurableFile yaml(tmp);
    yaml.append(sequence_to_yaml(desc));
    yaml.close();
    std::filesystem::rename(tmp, directory / kSequenceFileName, ec);
    if (ec) fail(ErrorCode::kIo, "cannot rename '{}': {}", tmp.string(), ec.message());
  }
  for (std::size_t i = 0; i < desc.cameras.size(); ++i) impl_->open_camera(desc.cameras[i]);
  if (desc.ground_truth) impl_->ground_truth.emplace(directory / kGroundTruthFileName);
  impl_->flush_all();  // headers on disk before the first frame
}

SequenceWriter::~SequenceWriter() {
  try {
    close();
  } catch (...) {  // NOLINT(bugprone-empty-catch): documented; call close() to see errors
  }
}

std::uint64_t SequenceWriter::write_frame(std::size_t camera, const cv::Mat& image, std::int64_t capture_time_ns,
                                          std::uint64_t device_sequence, std::uint32_t flags) {
  if (camera >= impl_->cameras.size())
    precondition_failed("SequenceWriter::write_frame: camera {} out of range (have {})", camera, impl_->cameras.size());
  CameraStreamWriter& w = *impl_->cameras[camera];
  const PinholeCamera& cam = w.camera.camera;
  if (w.camera.pixel_format == PixelFormat::kMjpeg)
    precondition_failed("SequenceWriter::write_frame: camera '{}' is mjpeg; use write_compressed_frame", cam.id);
  const int expected_type = w.camera.pixel_format == PixelFormat::kBgr24 ? CV_8UC3 : CV_8UC1;
  if (image.cols != cam.width || image.rows != cam.height || image.type() != expected_type)
    precondition_failed("SequenceWriter::write_frame: camera '{}' expects {}x{} {}, got {}x{} type {}", cam.id,
                        cam.width, cam.height, to_string(w.camera.pixel_format), image.cols, image.rows, image.type());
  impl_->check_order(w, camera, capture_time_ns);

  AVFrame* frame = w.frame.get();
  w.check(av_frame_make_writable(frame), "cannot reuse the frame buffer");
  for (int y = 0; y < cam.height; ++y) {
    const std::uint8_t* src = image.ptr<std::uint8_t>(y);
    std::uint8_t* dst = frame->data[0] + static_cast<std::ptrdiff_t>(y) * frame->linesize[0];
    if (expected_type == CV_8UC1) {
      std::memcpy(dst, src, static_cast<std::size_t>(cam.width));
    } else if (w.utvideo) {  // BGR → planar G, B, R (UT Video's GBRP), lossless
      std::uint8_t* g = dst;
      std::uint8_t* b = frame->data[1] + static_cast<std::ptrdiff_t>(y) * frame->linesize[1];
      std::uint8_t* r = frame->data[2] + static_cast<std::ptrdiff_t>(y) * frame->linesize[2];
      for (int x = 0; x < cam.width; ++x) {
        b[x] = src[3 * x + 0];
        g[x] = src[3 * x + 1];
        r[x] = src[3 * x + 2];
      }
    } else {
      for (int x = 0; x < cam.width; ++x) {  // BGR → BGR0 (FFV1's packed RGB layout), lossless
        dst[4 * x + 0] = src[3 * x + 0];
        dst[4 * x + 1] = src[3 * x + 1];
        dst[4 * x + 2] = src[3 * x + 2];
        dst[4 * x + 3] = 0;
      }
    }
  }
  frame->pts = static_cast<std::int64_t>(w.frames);
  w.check(avcodec_send_frame(w.encoder.get(), frame), "cannot encode a frame");
  std::size_t packets = 0;
  while (true) {
    const int ret = avcodec_receive_packet(w.encoder.get(), w.packet.get());
    if (ret == AVERROR(EAGAIN) || ret == AVERROR_EOF) break;
    w.check(ret, "cannot encode a frame");
    impl_->write_packet(w, w.packet.get(), capture_time_ns);
    av_packet_unref(w.packet.get());
    ++packets;
  }
  // Both lossless codecs are intra-only with no delay; a delayed packet would
  // carry the wrong capture time, so make the assumption loud.
  if (packets != 1) fail(ErrorCode::kIo, "'{}': the encoder returned {} packets for one frame", w.video.path().string(), packets);
  const std::uint64_t index = w.frames;
  impl_->append_timestamp(w, capture_time_ns, device_sequence, flags);
  impl_->maybe_flush();
  return index;
}

std::uint64_t SequenceWriter::write_compressed_frame(std::size_t camera, std::span<const std::uint8_t> jpeg,
                                                     std::int64_t capture_time_ns, std::uint64_t device_sequence,
                                                     std::uint32_t flags) {
  if (camera >= impl_->cameras.size())
    precondition_failed("SequenceWriter::write_compressed_frame: camera {} out of range (have {})", camera,
                        impl_->cameras.size());
  CameraStreamWriter& w = *impl_->cameras[camera];
  const PinholeCamera& cam = w.camera.camera;
  if (w.camera.pixel_format != PixelFormat::kMjpeg)
    precondition_failed("SequenceWriter::write_compressed_frame: camera '{}' is {}, not mjpeg", cam.id,
                        to_string(w.camera.pixel_format));
  const auto size = jpeg_frame_size(jpeg);
  if (!size) precondition_failed("SequenceWriter::write_compressed_frame: camera '{}': not a JPEG with a frame header", cam.id);
  if (size->first != cam.width || size->second != cam.height)
    precondition_failed("SequenceWriter::write_compressed_frame: camera '{}' expects {}x{}, the JPEG is {}x{}", cam.id,
                        cam.width, cam.height, size->first, size->second);
  impl_->check_order(w, camera, capture_time_ns);
  AVPacket* packet = w.packet.get();
  w.check(av_new_packet(packet, static_cast<int>(jpeg.size())), "cannot allocate a packet");
  std::memcpy(packet->data, jpeg.data(), jpeg.size());
  impl_->write_packet(w, packet, capture_time_ns);
  av_packet_unref(packet);
  const std::uint64_t index = w.frames;
  impl_->append_timestamp(w, capture_time_ns, device_sequence, flags);
  impl_->maybe_flush();
  return index;
}

void SequenceWriter::write_ground_truth(const FrameGroundTruth& truth) {
  if (impl_->closed) precondition_failed("SequenceWriter: write after close()");
  if (!impl_->ground_truth || !impl_->description.ground_truth)
    precondition_failed("SequenceWriter::write_ground_truth: the sequence was described without ground truth");
  const GroundTruthSchema& schema = *impl_->description.ground_truth;
  const std::size_t cameras = impl_->cameras.size();
  if (impl_->last_truth_frame && truth.frame_index <= *impl_->last_truth_frame)
    precondition_failed("SequenceWriter::write_ground_truth: frame {} after frame {}", truth.frame_index,
                        *impl_->last_truth_frame);
  if (truth.expression_weights.size() != schema.expressions.size())
    precondition_failed("SequenceWriter::write_ground_truth: {} expression weights, the schema names {}",
                        truth.expression_weights.size(), schema.expressions.size());
  if (truth.landmarks_world.size() != schema.landmark_count)
    precondition_failed("SequenceWriter::write_ground_truth: {} 3D landmarks, the schema says {}",
                        truth.landmarks_world.size(), schema.landmark_count);
  if (truth.landmarks_px.size() != cameras || truth.landmarks_visible.size() != cameras)
    precondition_failed("SequenceWriter::write_ground_truth: landmarks for {} cameras, the sequence has {}",
                        truth.landmarks_px.size(), cameras);
  for (std::size_t c = 0; c < cameras; ++c)
    if (truth.landmarks_px[c].size() != schema.landmark_count || truth.landmarks_visible[c].size() != schema.landmark_count)
      precondition_failed("SequenceWriter::write_ground_truth: camera {} has {} landmarks, the schema says {}", c,
                          truth.landmarks_px[c].size(), schema.landmark_count);

  nlohmann::json line;
  line["frame"] = truth.frame_index;
  nlohmann::json R = nlohmann::json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R.push_back(truth.head_R[c][r]);
  line["head_pose"] = {{"R", R}, {"t", {truth.head_t.x, truth.head_t.y, truth.head_t.z}}};
  line["expression_weights"] = truth.expression_weights;
  nlohmann::json world = nlohmann::json::array();
  for (const glm::dvec3& p : truth.landmarks_world) world.push_back({p.x, p.y, p.z});
  line["landmarks_world"] = std::move(world);
  nlohmann::json per_camera = nlohmann::json::object();
  for (std::size_t c = 0; c < cameras; ++c) {
    nlohmann::json points = nlohmann::json::array();
    for (std::size_t i = 0; i < schema.landmark_count; ++i)
      points.push_back({truth.landmarks_px[c][i].x, truth.landmarks_px[c][i].y, truth.landmarks_visible[c][i] ? 1 : 0});
    per_camera[impl_->description.cameras[c].camera.id] = std::move(points);
  }
  line["landmarks_px"] = std::move(per_camera);
  impl_->ground_truth->append(line.dump() + "\n");
  impl_->last_truth_frame = truth.frame_index;
  impl_->maybe_flush();
}

void SequenceWriter::flush() {
  if (!impl_->closed) impl_->flush_all();
}

void SequenceWriter::close() { impl_->close_all(); }

std::uint64_t SequenceWriter::frame_count(std::size_t camera) const {
  if (camera >= impl_->cameras.size())
    precondition_failed("SequenceWriter::frame_count: camera {} out of range (have {})", camera, impl_->cameras.size());
  return impl_->cameras[camera]->frames;
}

const std::filesystem::path& SequenceWriter::directory() const noexcept { return impl_->directory; }

}  // namespace facestream
