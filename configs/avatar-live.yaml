# The live expression-driven avatar on V4L2 cameras
# (`facestream avatar configs/avatar-live.yaml`): the cameras of
# configs/capture.yaml, calibrated by the sequence.yaml directory named in
# source.calibration (else one camera of fov_y_deg at the origin), through
# Viola-Jones + DoG-AAM tracking, fusion, the ICT expression fit, feature
# weights, incremental spectral re-sampling and EGL splats, shown next to
# the camera view. Everything else as configs/avatar-replay.yaml. Units are
# in the key names; relative paths are from the project root.
pipeline:
  source:
    kind: v4l2                    # replay | v4l2
    sequence: out/demo/sequence   # replay: a recorded sequence directory (facestream rig ... --out DIR)
    mode: realtime                # realtime (recorded pace) | fast (as fast as the graph takes frames)
    loop: false
    frames: 0                     # per camera, 0 = all
    prefetch_frames: 2            # frames decoded ahead per camera, [0, 64]
    max_lateness_ms: 66           # realtime: frames later than this are dropped (undecoded) like a camera overrun; 0 = never
    capture_config: configs/capture.yaml  # v4l2: the cameras
    calibration: ""               # v4l2: a sequence.yaml directory with the cameras' calibration ("" = from fov_y_deg)
    fov_y_deg: 55                 # v4l2 without calibration: vertical field of view, degrees
  sync:
    tolerance_periods: 0.5        # frames of different cameras match within this fraction of a frame period
    stall_periods: 3              # a camera this many periods behind is left out until it catches up
  max_in_flight: 2                # synchronised sets inside the graph; more are dropped (latest-frame semantics)
  warmup_frames: 15               # left out of the latency summaries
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
    max_hole_px: 4                # hole-filling reach for the live render, pixels (-1: render.hole_fill.max_hole_px): 3-px points leave gaps of up to 4 px where the skin stretches or turns away
    cull_back_facing: true        # the head is an oriented mesh: drop surfels facing away (lip lining, back of the head) that else show through pixel gaps as dark speckles (false: render.culling.back_facing)
    point_size_px: 3              # points method sprite edge, pixels (-1: render.points.point_size_px): ~23k even samples at 320x240 lie up to 3 px apart
    llvmpipe_threads: 0           # Mesa llvmpipe rasteriser threads (LP_NUM_THREADS) when unset; 0 = on the render thread, -1 = Mesa's default
  output:
    side_by_side: true            # video: camera view with landmarks | render
    video_codec: mjpeg            # mjpeg | ffv1, in Matroska
    video_height_px: 240          # video frame height, pixels (0: the camera's): 240 is the render's own for 640x480 cameras at scale 0.5, so nothing is upscaled; 480 cost 4.9 ms of sink CPU per set against 1.6
    window_width: 640             # --window, pixels
    window_height: 480
  avatar:
    enabled: true
    fit_from: world               # world: fused 3D landmarks (2+ cameras) | pixels: the first tracked camera's 2D landmarks
    ignore_ibug: [2, 3, 4, 5, 11, 12, 13, 14]  # left out of the fit: the jaw's sides, as configs/avatar-replay.yaml; this config's IMM-58 model's jaw is never fitted (its contour is spaced unlike iBUG 2-14)
    identity: -1                  # ICT identity shape 0 ... 9 for the avatar's face, -1 = the generic face
    identity_weight: 1.0          # its weight, unitless
    fit:                          # stages/avatar/expression_fitter.h
      regularization: 0.2         # Tikhonov weight on |w|^2, relative to the landmarks' data term, unitless
      sparsity: 0.0               # sparsity prior (L1 on w >= 0), a dead zone in weight units (configs/avatar-replay.yaml); off here: the per-camera IMM-58 landmarks are ~7x less accurate than the multi-view ones it was measured with
      temporal_smoothing: 0.3     # weight on |w - w_prev|^2, same units: trades jitter for lag
      relaxed_min_weight: 0.0     # off: the relaxed refit (configs/avatar-replay.yaml) is measured on replayed rigs, not yet on live cameras
      relaxed_penalty_scale: 1.0
      iterations: 20              # most alternations / LM iterations per frame
      tolerance: 0.0001           # stop when no weight moves more than this, unitless
