# `facestream bench network configs/bench-network.yaml` (root: it makes
# network namespaces): four remote cameras, the two cameras of `sequence`
# sent by each of two capture hosts (sender namespaces, real `facestream
# send` processes) over veth to this process, against the same four cameras
# replayed locally in the same run. Per encoding: fps, capture-to-delivery
# latency (p50/p99), drops, bandwidth.
bench_network:
  sequence: out/demo/sequence   # a 640x480 30 fps 2-camera recording (tools/demo makes it)
  encodings: [jpeg, raw]
  duration_s: 8                 # measured, per encoding, seconds
  warmup_s: 2                   # after the senders start, not measured (clock and first sender report), seconds
  jitter_latency_ms: 20         # the receiver's jitter buffer, milliseconds
  jpeg_quality: 90
  out: out/bench/network.json
