# `facestream send configs/send.yaml`: a capture host publishing its cameras
# to the processing host as RTP streams (stages/network). The processing host
# lists the same cameras under pipeline.source.network (configs/network.yaml).
send:
  # Exactly one source: a recorded sequence replayed in its recorded rhythm
  # as if its cameras were live (for tests and demos), or V4L2 cameras
  # (capture_config: a file whose capture: section lists them, configs/capture.yaml).
  source:
    sequence: out/demo/sequence
    # capture_config: configs/capture.yaml
    cameras: []      # sequence: ids of its cameras this host sends, in port order; [] = all
    loop: true       # sequence: start again at the end
    speed: 1         # sequence: replay speed, (0, 1]; below 1 the cameras' fps is fps x speed (the receiver's config must say so)
    frames: 0        # frames per camera, 0 = all (live: until stopped)
    max_lateness_ms: 66  # sequence: a frame this late is skipped like a camera overrun; 0 = never
  # The processing host (an IP address or a name).
  receiver_host: 127.0.0.1
  # Camera k of this host sends RTP to first_port + 2k and RTCP to the port
  # after it; [1024, 65000]. A second capture host uses other ports.
  first_port: 5000
  # UDP port this host serves its clock on (GstNetTimeProvider); the
  # processing host follows it to put capture times on its own clock.
  # 0 = serve none (another process on this host serves it).
  clock_port: 5100
  # raw: lossless BGR (RFC 4175), 221 Mbit/s for 640x480 at 30 fps, per camera;
  # jpeg: RFC 2435 at jpeg_quality [1, 100], a few Mbit/s per camera.
  encoding: jpeg
  jpeg_quality: 90
  # Largest RTP packet, bytes, [576, 65000]: under the link's MTU (1500 on Ethernet).
  mtu_bytes: 1400
  # Least time between two RTCP sender reports, milliseconds, >= 10. A
  # receiver maps a (re)started stream onto the shared clock after the first.
  rtcp_interval_ms: 100
  # Resending packets the receiver reports lost (RFC 4588 RTX, asked for by
  # RTCP NACK): at 1 % packet loss a 640x480 JPEG frame (~28 packets) is
  # otherwise lost one time in four. The receiver must have it on too
  # (pipeline.source.network.retransmission).
  retransmission:
    enabled: true
    buffer_ms: 100             # sent packets kept for resending, milliseconds, [1, 1000]
    first_feedback_port: 5200  # camera k takes the receiver's RTCP (NACKs) on this port + k, UDP, [1024, 65000]
  # For tests only: this host's clock runs this far ahead of CLOCK_MONOTONIC
  # (milliseconds) and this much fast (parts per million). 0 on real hosts.
  test_clock_offset_ms: 0
  test_clock_drift_ppm: 0
