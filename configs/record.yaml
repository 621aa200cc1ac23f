# `facestream record configs/record.yaml --out DIR [--duration S] [--frames N]`:
# live V4L2 cameras into a recorded sequence (replay/FORMAT.md; LiveRecorder in
# stages/capture/include/facestream/capture/live_recorder.h).
#
# Any capture config works as CONFIG (configs/capture.yaml documents the
# `capture:` keys; absent ones keep their defaults); this file adds the
# `record:` block, whose keys all appear below with their defaults.
capture:
  formats: [yuyv, mjpeg]   # YUYV is stored as lossless FFV1 (bgr24), MJPEG untouched (mjpeg)
  width_px: 640
  height_px: 480
  fps: 30
  cameras:
    - id: cam0
      device: /dev/video0
    - id: cam1
      device: /dev/video1
record:
  # The crash guarantee: a kill -9 or power loss loses at most the last
  # flush_interval_ms plus one frame (every file is closed at a cluster and
  # fdatasync()ed this often), milliseconds, [0, 60000]; 0 = after every
  # frame (one fdatasync per frame per camera).
  flush_interval_ms: 500
  # FFV1 encoder threads, [1, 16]. One encodes 640x480 in a few ms, enough
  # for two cameras at 30 fps; raise it for more or larger cameras.
  encoder_threads: 1
  # Frames per camera that may wait for the encoder, [1, 1024]. A full queue
  # drops the new frame (counted) and flags the next one recorded as a gap;
  # 8 frames at 30 fps ride out a 260 ms stall of the disk. Queued frames are
  # in memory only, so a crash loses up to flush_interval_ms plus this many
  # frames: keep it small where the crash guarantee matters.
  queue_frames: 8
  # A camera that cannot be opened when recording starts: `fail` stops with
  # an error naming it before anything is written; `skip` records the
  # others (at least one must open). A camera that dies while recording is
  # always reopened with back-off (capture.retry_backoff_*_ms).
  camera_open_failure: fail
  # Calibration written into sequence.yaml: a sequence.yaml-style file (or a
  # sequence directory) with one camera per id at the granted size, e.g.
  # from `facestream calibrate`; relative to the project root. "" = nominal
  # intrinsics from nominal_fov_y_deg, marked "uncalibrated" in `source`.
  calibration: ""
  # Vertical field of view of uncalibrated cameras, degrees, (1, 179).
  nominal_fov_y_deg: 55
