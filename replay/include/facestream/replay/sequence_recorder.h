// SequenceRecorder: the thread-safe, asynchronous front of a SequenceWriter
// for live sources (`facestream record`).
//
// What it does
//   Any number of producer threads (one per camera) submit frames with their
//   capture time, device sequence number and flags; a bounded queue per
//   camera hands them to one writer thread that encodes and appends them
//   (SequenceWriter: FFV1 for images, untouched JPEG for MJPEG). A producer
//   never waits for the encoder or the disk, so a slow fdatasync cannot make
//   a camera miss frames at the driver. The recorder knows nothing about
//   where frames come from (no V4L2 here): the caller passes pixels and
//   timestamps.
//
// Why a queue per camera and one writer thread
//   SequenceWriter is single-threaded; one thread writing every camera keeps
//   it so without a lock around the encoder. A full queue (the encoder is
//   slower than the cameras) drops the new frame and counts it, and the next
//   frame this camera writes carries kFrameSequenceGap, so the recording says
//   where it lost frames; a recording never silently skips one. A frame the
//   writer refuses (a camera's corrupt JPEG) is dropped the same way and the
//   recording goes on; only a failed write (disk full, I/O error) ends it.
//
// Crash safety
//   Inherits SequenceWriter's: all but the last flush_interval_ms plus one
//   frame survive a kill -9. The writer thread also flushes when no frame
//   has come for flush_interval_ms (every camera down), so frames written
//   just before an outage are on disk during it.
//
// Inputs / outputs
//   in:  RecorderFrame via submit() (any thread);
//   out: the sequence directory; stats() per camera at any time.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "facestream/replay/sequence.h"
#include "facestream/replay/sequence_writer.h"

namespace facestream {

/// One frame handed to the recorder. Exactly one of `image` (bgr24/gray8
/// cameras: camera size, CV_8UC3 or CV_8UC1) and `jpeg` (mjpeg cameras: the
/// bytes as the camera sent them) is set, matching the camera's pixel_format.
struct RecorderFrame {
  std::size_t camera = 0;             ///< index into the description's cameras
  std::int64_t capture_time_ns = 0;   ///< CLOCK_MONOTONIC, ns; must exceed this camera's previous one
  std::uint64_t device_sequence = 0;  ///< the device's own counter (V4L2 sequence)
  std::uint32_t flags = 0;            ///< FrameFlags bits (the recorder may add kFrameSequenceGap)
  cv::Mat image;                      ///< owned by the frame (the caller must not write to it afterwards)
  std::vector<std::uint8_t> jpeg;
};

/// Per-camera recorder counters. Every frame submitted is counted in exactly
/// one of frames_written and the dropped_* fields (once close() returned).
struct RecorderCameraStats {
  std::uint64_t frames_submitted = 0;
  std::uint64_t frames_written = 0;
  std::uint64_t dropped_queue_full = 0;       ///< the writer was behind by queue_frames frames
  std::uint64_t dropped_not_increasing = 0;   ///< capture time not after the previous frame's
  std::uint64_t dropped_rejected = 0;         ///< refused by the writer: a JPEG without a frame header or of another size
  std::uint64_t dropped_after_write_error = 0;  ///< submitted after (or queued at) a write failure
  std::uint64_t gaps_flagged = 0;             ///< frames written with kFrameSequenceGap
  std::uint64_t device_errors_flagged = 0;    ///< frames written with kFrameDeviceError
  std::size_t queue_high_water = 0;           ///< most frames ever waiting for the writer
  std::uint64_t dropped_total() const noexcept {
    return dropped_queue_full + dropped_not_increasing + dropped_rejected + dropped_after_write_error;
  }
};

class SequenceRecorder {
 public:
  struct Config {
    /// Frames per camera that may wait for the writer thread, >= 1. At 30 fps
    /// 8 frames absorb a 260 ms stall of the disk or the encoder.
    std::size_t queue_frames = 8;
  };

  /// Creates the sequence (SequenceWriter's constructor: `directory` must not
  /// exist or be empty; throws as it does) and starts the writer thread.
  SequenceRecorder(const std::filesystem::path& directory, const SequenceDescription& description,
                   const SequenceWriter::Config& writer, const Config& config);
  /// Calls close(), swallowing its error (call close() yourself to see it).
  ~SequenceRecorder();
  SequenceRecorder(const SequenceRecorder&) = delete;
  SequenceRecorder& operator=(const SequenceRecorder&) = delete;

  /// Queues one frame for writing; thread-safe, never blocks on the encoder
  /// or the disk. Returns true if the frame was queued, false if it was
  /// dropped (counted in stats(): queue full, time not increasing, a write
  /// already failed, or close() was called). Throws std::invalid_argument if
  /// `frame.camera` is out of range or the payload does not match the
  /// camera's pixel_format (image for bgr24/gray8, jpeg for mjpeg).
  bool submit(RecorderFrame frame);

  /// Writes every queued frame, closes the sequence (SequenceWriter::close)
  /// and stops the writer thread. Idempotent. Throws Error(kIo) naming the
  /// file if a write failed at any point (frames before it are on disk and
  /// readable; later ones were dropped and counted).
  void close();

  /// Counters of camera `camera` (a snapshot; thread-safe).
  RecorderCameraStats stats(std::size_t camera) const;
  /// The first write failure ("" if none); thread-safe.
  std::string write_error() const;
  const SequenceDescription& description() const noexcept;
  const std::filesystem::path& directory() const noexcept;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace facestream
