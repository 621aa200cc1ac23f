# `facestream bench pipeline`: throughput and latency of the streaming graph
# with 1, 2 and 4 cameras at 640x480 @ 30 fps, replayed from virtual-rig
# recordings in realtime and fast mode, plus a resident-memory soak.
# Units are in the key names; relative paths are from the project root.
bench_pipeline:
  pipeline_config: configs/demo.yaml   # every graph setting (tracking, fusion, resampling, rendering)
  rig_config: configs/rig-2cam.yaml    # face, motion, lighting and noise of the recordings
  sequences_dir: out/bench/pipeline    # recordings are made here once and reused
  duration_s: 4                        # length of each recording, seconds
  camera_counts: [1, 2, 4]             # 1: one frontal camera; 2: the rig's stereo pair; more: a ring
  ring_span_deg: 60                    # ring layouts: first to last camera, degrees
  modes: [realtime, fast]              # realtime: recorded pace, drops counted; fast: every frame, throughput
  soak_cameras: 4                      # RSS soak: this many cameras, realtime, looping
  soak_s: 20                           # soak length, seconds (RSS sampled every 0.5 s); 0 = no soak
  soak_window_s: 10                    # soak report: fps, drops, latency and RSS per window of this length, seconds
  warmup_frames: 5                     # rendered frames left out of the latency figures (replaces pipeline.warmup_frames)
