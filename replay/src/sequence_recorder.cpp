#include "facestream/replay/sequence_recorder.h"

#include <chrono>
#include <condition_variable>
#include <deque>
#include <limits>
#include <mutex>
#include <thread>

#include <opencv2/core.hpp>

#include "facestream/core/error.h"

namespace facestream {

struct SequenceRecorder::Impl {
  struct CameraQueue {
    std::deque<RecorderFrame> frames;
    std::int64_t last_submitted_ns = std::numeric_limits<std::int64_t>::min();
    bool gap_pending = false;  // a frame of this camera was dropped: flag the next one queued
    bool rejected = false;     // the writer refused a frame: flag the next one written
    RecorderCameraStats stats;
  };

  Impl(const std::filesystem::path& directory, const SequenceDescription& description_in,
       const SequenceWriter::Config& writer_config, const Config& config_in)
      : description(description_in),
        config(config_in),
        flush_interval(std::chrono::milliseconds(writer_config.flush_interval_ms > 0 ? writer_config.flush_interval_ms : 1)),
        writer(directory, description_in, writer_config),
        queues(description_in.cameras.size()) {}

  // The writer thread: oldest queued frame first, flushes when idle.
  void run();

  SequenceDescription description;
  Config config;
  std::chrono::milliseconds flush_interval;
  SequenceWriter writer;  // touched by the writer thread only (and by close() after it ended)

  mutable std::mutex mutex;
  std::condition_variable wake;
  std::vector<CameraQueue> queues;
  bool closing = false;
  bool closed = false;
  std::string error;  // first write failure
  std::thread thread;
};

void SequenceRecorder::Impl::run() {
  bool unflushed = false;
  std::unique_lock lock(mutex);
  for (;;) {
    const auto has_frame = [&] {
      for (const CameraQueue& q : queues)
        if (!q.frames.empty()) return true;
      return false;
    };
    if (!wake.wait_for(lock, flush_interval, [&] { return closing || has_frame(); })) {
      // No frame for a whole flush interval (every camera down or stalled):
      // make what was written durable now rather than at the next frame.
      if (unflushed && error.empty()) {
        lock.unlock();
        try {
          writer.flush();
        } catch (const std::exception& e) {
          lock.lock();
          error = e.what();
          continue;
        }
        lock.lock();
        unflushed = false;
      }
      continue;
    }
    if (!has_frame()) break;  // closing and drained
    // The oldest frame of all cameras first, so the files grow in step.
    std::size_t pick = queues.size();
    for (std::size_t c = 0; c < queues.size(); ++c)
      if (!queues[c].frames.empty() &&
          (pick == queues.size() || queues[c].frames.front().capture_time_ns < queues[pick].frames.front().capture_time_ns))
        pick = c;
    RecorderFrame frame = std::move(queues[pick].frames.front());
    queues[pick].frames.pop_front();
    if (!error.empty()) {
      ++queues[pick].stats.dropped_after_write_error;
      continue;
    }
    if (queues[pick].rejected) frame.flags |= kFrameSequenceGap;
    queues[pick].rejected = false;
    lock.unlock();
    std::string failure;
    bool refused = false;
    try {
      if (frame.jpeg.empty())
        writer.write_frame(frame.camera, frame.image, frame.capture_time_ns, frame.device_sequence, frame.flags);
      else
        writer.write_compressed_frame(frame.camera, frame.jpeg, frame.capture_time_ns, frame.device_sequence, frame.flags);
    } catch (const std::invalid_argument&) {
      // Checked by the writer before it writes anything (the JPEG header
      // states another size, or there is none): this frame is unusable, the
      // files are intact.
      refused = true;
    } catch (const std::exception& e) {
      failure = e.what();
    }
    lock.lock();
    RecorderCameraStats& s = queues[pick].stats;
    if (refused) {
      ++s.dropped_rejected;
      queues[pick].rejected = true;
      continue;
    }
    if (!failure.empty()) {
      if (error.empty()) error = failure;
      ++s.dropped_after_write_error;
      continue;
    }
    unflushed = true;
    ++s.frames_written;
    if (frame.flags & kFrameSequenceGap) ++s.gaps_flagged;
    if (frame.flags & kFrameDeviceError) ++s.device_errors_flagged;
  }
}

SequenceRecorder::SequenceRecorder(const std::filesystem::path& directory, const SequenceDescription& description,
                                   const SequenceWriter::Config& writer, const Config& config) {
  if (config.queue_frames < 1) precondition_failed("SequenceRecorder: queue_frames must be >= 1, got 0");
  impl_ = std::make_unique<Impl>(directory, description, writer, config);
  impl_->thread = std::thread([impl = impl_.get()] { impl->run(); });
}

SequenceRecorder::~SequenceRecorder() {
  try {
    close();
  } catch (...) {  // NOLINT(bugprone-empty-catch): documented: call close() to see the error
  }
}

bool SequenceRecorder::submit(RecorderFrame frame) {
  Impl& m = *impl_;
  if (frame.camera >= m.description.cameras.size())
    precondition_failed("SequenceRecorder::submit: camera {} out of range (the sequence has {})", frame.camera,
                        m.description.cameras.size());
  const SequenceCamera& cam = m.description.cameras[frame.camera];
  if (cam.pixel_format == PixelFormat::kMjpeg) {
    if (frame.jpeg.empty())
      precondition_failed("SequenceRecorder::submit: camera '{}' is mjpeg and needs the JPEG bytes", cam.camera.id);
  } else {
    const int type = cam.pixel_format == PixelFormat::kGray8 ? CV_8UC1 : CV_8UC3;
    if (!frame.jpeg.empty() || frame.image.cols != cam.camera.width || frame.image.rows != cam.camera.height ||
        frame.image.type() != type)
      precondition_failed("SequenceRecorder::submit: camera '{}' ({}) needs a {}x{} image of type {}, got {}x{} type {}",
                          cam.camera.id, to_string(cam.pixel_format), cam.camera.width, cam.camera.height, type,
                          frame.image.cols, frame.image.rows, frame.image.type());
  }
  std::lock_guard lock(m.mutex);
  Impl::CameraQueue& q = m.queues[frame.camera];
  ++q.stats.frames_submitted;
  if (m.closing || !m.error.empty()) {
    ++q.stats.dropped_after_write_error;
    return false;
  }
  if (frame.capture_time_ns <= q.last_submitted_ns) {
    ++q.stats.dropped_not_increasing;
    q.gap_pending = true;
    return false;
  }
  if (q.frames.size() >= m.config.queue_frames) {
    ++q.stats.dropped_queue_full;
    q.gap_pending = true;
    return false;
  }
  if (q.gap_pending) frame.flags |= kFrameSequenceGap;
  q.gap_pending = false;
  q.last_submitted_ns = frame.capture_time_ns;
  q.frames.push_back(std::move(frame));
  q.stats.queue_high_water = std::max(q.stats.queue_high_water, q.frames.size());
  m.wake.notify_one();
  return true;
}

void SequenceRecorder::close() {
  Impl& m = *impl_;
  {
    std::lock_guard lock(m.mutex);
    if (m.closed) return;
    m.closing = true;
  }
  m.wake.notify_one();
  if (m.thread.joinable()) m.thread.join();
  std::string close_error;
  try {
    m.writer.close();  // completes the files even after a failed write: what is on disk stays readable
  } catch (const std::exception& e) {
    close_error = e.what();
  }
  std::lock_guard lock(m.mutex);
  m.closed = true;
  if (m.error.empty()) m.error = close_error;
  if (!m.error.empty()) fail(ErrorCode::kIo, "recording {}: {}", m.writer.directory().string(), m.error);
}

RecorderCameraStats SequenceRecorder::stats(std::size_t camera) const {
  std::lock_guard lock(impl_->mutex);
  if (camera >= impl_->queues.size())
    precondition_failed("SequenceRecorder::stats: camera {} out of range (the sequence has {})", camera,
                        impl_->queues.size());
  return impl_->queues[camera].stats;
}

std::string SequenceRecorder::write_error() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->error;
}

const SequenceDescription& SequenceRecorder::description() const noexcept { return impl_->description; }
const std::filesystem::path& SequenceRecorder::directory() const noexcept { return impl_->writer.directory(); }

}  // namespace facestream
