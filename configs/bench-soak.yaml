# `facestream bench pipeline --config configs/bench-soak.yaml --report F.json --plot DIR`:
# the 30-minute soak of issue 9 alone. The rig's stereo pair (640x480 @ 30 fps,
# 4 s recording) replays in a loop in realtime through the whole graph of
# configs/demo.yaml; the report's `soak` block has fps, drops, end-to-end
# latency and resident memory per window, and the growth from the first
# window to the last (goal: RSS growth < 1 %, no growth in drops or latency).
# Units are in the key names; relative paths are from the project root.
bench_pipeline:
  pipeline_config: configs/demo.yaml
  rig_config: configs/rig-2cam.yaml
  sequences_dir: out/bench/pipeline    # the same recordings as configs/bench-pipeline.yaml
  duration_s: 4                        # length of the looped recording, seconds
  camera_counts: []                    # no throughput runs: the soak only
  ring_span_deg: 60
  modes: [realtime]
  soak_cameras: 2                      # the stereo pair
  soak_s: 1800                         # 30 minutes
  soak_window_s: 60                    # one report line per minute
  warmup_frames: 5
