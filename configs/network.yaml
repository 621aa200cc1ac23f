# The streaming pipeline on network cameras (`facestream run configs/network.yaml`):
# the two cameras of the demo rig, each streamed by a capture host running
# `facestream send configs/send.yaml` (here both on this machine: the rig
# recording replayed as live cameras). Everything after the source is the
# demo's (configs/demo.yaml). Units are in the key names; relative paths are
# from the project root.
pipeline:
  source:
    kind: network                 # replay | v4l2 | network
    frames: 0                     # per camera, 0 = until stopped
    calibration: out/demo/sequence  # a sequence.yaml directory with the cameras' calibration ("" = from fov_y_deg)
    fov_y_deg: 55                 # without calibration: vertical field of view, degrees
    network:
      jitter_latency_ms: 20       # rtpbin jitter buffer, [0, 1000]: absorbs this much jitter and adds as much latency
      stall_timeout_ms: 500       # a camera silent this long is "retrying" (its capture host is gone)
      clock_max_error_ms: 0.5     # frames wait ("network_unsynced") until the sender's clock is known this well
      retransmission:             # ask the capture hosts to resend lost packets (RTCP NACK -> RFC 4588 RTX); their send.retransmission must be on
        enabled: true
        request_delay_ms: 0       # wait after a sequence gap before asking, [0, 100]: room for reordering, none on a LAN
        retry_timeout_ms: 0       # ask again after this long, [0, 1000]; 0 = from the measured round trip
        feedback_interval_ms: 5   # least time between two RTCP packets per camera, [1, 1000]: a NACK rides on the next; ~0.1 Mbit/s a camera at 5
      encoding: jpeg              # raw | jpeg, as the senders send (every camera unless it says otherwise)
      width_px: 640
      height_px: 480
      fps: 30
      cameras:                    # ids match the calibration; RTP on port, RTCP on port + 1
        - id: cam0
          port: 5000
          clock_host: 127.0.0.1   # the capture host serving this camera's clock (send.clock_port)
          clock_port: 5100
          feedback_port: 5200     # the capture host's port for this camera's RTCP feedback (send.retransmission.first_feedback_port + k)
        - id: cam1
          port: 5002
          clock_host: 127.0.0.1
          clock_port: 5100
          feedback_port: 5201
  sync:
    tolerance_periods: 0.5        # frames of different cameras match within this fraction of a frame period
    stall_periods: 3              # a camera this many periods behind is left out until it catches up
  max_in_flight: 2                # synchronised sets inside the graph; more are dropped (latest-frame semantics)
  warmup_frames: 15               # left out of the latency summaries
  heap_trim_interval_s: 10        # seconds between returns of freed heap pages to the system (malloc_trim); 0 = never
  tracking:
    aam_config: configs/aam.yaml  # detect, aam.fit, aam.tracker
    aam_model: out/aam/dog.model  # facestream aam train --variant dog --out out/aam/dog.model
    max_gap_frames: 3             # re-detect a camera whose last tracked frame is further back than this
    fit_failure_residual_rms: 1.0 # normalised appearance units: a tracked fit above it is re-detected (rig renders fit at 0.7-0.95; 0.75 lost half the frames)
  model:                          # the head model (the avatar's face); for a rig recording, the rig's face (configs/rig-2cam.yaml rig.face, rig.seed)
    model: auto                   # auto (ict when the datasets exist, else procedural) | ict | procedural
    points: 150000                # surfels of the head model, [1000, 5e6]
    imm_image: 01-1m              # IMM photo (frontal, neutral) that colours the face
    texture_px: 1024              # UV texture edge, pixels, [128, 4096]
    seed: 7                       # surfel sampling
  fusion:
    min_pose_anchors: 6           # rigid landmarks needed for a head pose
    max_reprojection_px: 12       # triangulated landmarks worse than this (RMS px) use the ray-plane estimate
    max_pose_rms_m: 0.015         # head poses whose anchors reproject worse than this (RMS, metres at the head) count as lost
    max_triangulation_offset_m: 0.01  # triangulated landmarks further than this from the ray-plane estimate are not used
  pose_anchors_ibug: [27, 33, 36, 39, 42, 45, 48, 54]  # eye corners, bridge, subnasale, mouth corners (measured best of 4 sets on the rig)
  features:
    margin_rel_iod: 0.05          # region dilation, fraction of the outer-eye-corner distance
    brow_half_thickness_rel_iod: 0.06
    forehead_rel_iod: 0.6
    skin_weight: 1.0              # w on skin, unitless
    feature_weight: 0.5           # w on eyes, brows, lips (Kim et al. 2012)
    propagation_radius_rel_spacing: 4.0  # unused here (the model frame sees every point)
  model_frame:
    resolution_mm: 1.0            # frontal label raster pixel, millimetres
    min_facing: 0.1               # least cosine between a labelled point's normal and the face direction
    depth_margin_m: 0.035         # points deeper than this behind the deepest landmark stay unlabelled, metres
  resample:
    config: configs/resample.yaml # spectral sampler settings and incremental.halo_cells
    target_splats: 20000          # samples of the first pass (uniform weights); feature regions add to it
    min_interval_ms: 250          # least time between two incremental passes, milliseconds
    thread_nice: 19               # nice value of the re-sampling thread, [0, 19]: at 19 a pass runs on what tracking and rendering leave
    positions: input              # input | surface | sampler (the config's): where the live samples lie; surface made the incremental pass 5x slower (realtime rig-2cam, p50 338 vs 68 ms) and the drawn samples 3x older (15 vs 5 frames)
  render:
    config: configs/render.yaml
    method: points                # splat | compute | points: at 320x240, 23.6k samples look clean as hole-filled points, at a third of splat's CPU (8.4 vs 34 ms on llvmpipe)
    view_camera: 0                # the model is drawn from this calibrated camera's viewpoint
    scale: 0.5                    # render size as a fraction of that camera's image, (0, 1]
    max_hole_px: 2                # hole-filling reach for the live render, pixels (-1: render.hole_fill.max_hole_px); holes here are 1-2 px
    llvmpipe_threads: 0           # Mesa llvmpipe rasteriser threads (LP_NUM_THREADS) when unset; 0 = on the render thread, -1 = Mesa's default
  output:
    side_by_side: true            # video: camera view with landmarks | render
    video_codec: mjpeg            # mjpeg | ffv1, in Matroska
    video_height_px: 240          # video frame height, pixels (0: the camera's): 240 is the render's own for 640x480 cameras at scale 0.5, so nothing is upscaled; 480 cost 4.9 ms of sink CPU per set against 1.6
    window_width: 640             # --window, pixels
    window_height: 480
