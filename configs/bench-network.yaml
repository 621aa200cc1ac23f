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
  retransmission: true          # the senders resend lost packets (RTCP NACK -> RFC 4588 RTX), the receiver asks
  out: out/bench/network.json
  # Tracking accuracy on the remote cameras against local (`accuracy` in the
  # report): the pipeline below on the sequence replayed locally in realtime,
  # then from a capture host sending its cameras (JPEG) with each loss below
  # dropped at random on the receiver's side of the wire (nftables: the host
  # kernel has no sch_netem); measured against the sequence's ground truth.
  accuracy:
    pipeline_config: configs/avatar-replay.yaml  # "" = leave the case out
    duration_s: 25              # tracked per remote run (its clock warm-up, ~0.3 s, included), seconds
    loss_percent: [0, 1]        # a remote run per value: UDP datagrams dropped at random, percent
    retransmission: [off, on]   # ... for each of these: lost packets resent (RTCP NACK -> RTX) or not
    speed: 0.2                  # the sender's replay speed, (0, 1]: 0.2 = 6 fps cameras, which a 2-core machine under other builds tracks frame by frame; the local run then tracks the same 150 frames in fast mode. 1: both realtime (the machine's load shows)
