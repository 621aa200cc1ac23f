# The live expression-driven avatar on the hard rig recording
# (`facestream rig configs/rig-4cam-wide.yaml --out out/rig-4cam-wide/sequence`,
# then `facestream avatar configs/avatar-replay-4cam.yaml`): configs/avatar-replay.yaml
# on four ring cameras and a face outside the AAM training split (ICT identity 8,
# IMM 33-1m), the head model matching the rig's face. What follows is the
# description of configs/avatar-replay.yaml: the streaming pipeline of
# configs/demo.yaml (two calibrated rig cameras replayed at the recorded pace,
# Viola-Jones + DoG-AAM tracking, fusion, feature weights, incremental
# spectral re-sampling, EGL splats) with the 53 ICT FaceKit expression
# weights and the head pose fitted to the fused landmarks every frame, and
# the simplified face drawn deformed by them, next to the camera view.
# configs/avatar-live.yaml is the same on V4L2 cameras. tools/demo records
# the sequence and trains the AAM first. Units are in the key names;
# relative paths are from the project root.
pipeline:
  source:
    kind: replay                  # replay | v4l2
    sequence: out/rig-4cam-wide/sequence  # replay: a recorded sequence directory (facestream rig ... --out DIR)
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
    aam_model: out/aam/rig68-intensity.model  # 68 points, intensity, trained on ICT renders (tools/demo: facestream aam render-training + aam train); rig-2cam, fast: 1.4 deg rotation median against DoG's 3.3 (README, "Which feature image the tracker fits")
    method: multiview             # multiview: one 3D face fitted in every camera at once (stages/track/multiview_face_tracker.h) | per_camera: a 2D AAM tracker per camera, then fusion
    multiview:                    # the multi-view 2D+3D AAM tracker
      constraint_weight: 0.2      # K of the 2D+3D constraint, unitless: each AAM iteration keeps 1/(1+K) of the image's step
      passes: 2                   # per frame: a rigid pass (pose to rigid_landmarks), then joint passes, [1, 4]
      rigid_landmarks: [27, 33, 36, 39, 42, 45, 48, 54]  # iBUG-68: bridge, subnasale, eye and mouth corners
      rigid_expression_scale_m: 0.003  # metres: in the rigid pass a rigid landmark counts 1 / (1 + (d / this)^2), d how far the expression the frame starts from (the prediction) moves it off the neutral face, so the mouth corners of a smile or an open jaw the prediction knows only in part no longer tilt the head (0: all count fully); fast, side by side with 0: goal shapes' error / true mean rig-2cam 0.427 -> 0.408, 4-camera ring 0.764 -> 0.754 (brows' r 0.66 / 0.73 -> 0.74 / 0.82: an open jaw had raised both), IMM 33 texture + identity 8 on rig-2cam's motion 0.658 -> 0.607; rotation median 1.22 -> 1.17 and 1.34 -> 1.29 deg; 2 and 5 mm give within 0.02 of 3
      joint_pose: false           # false: the joint pass fits the weights at the rigid pass's pose (rig-2cam: 3.1 vs 4.5 deg median)
      shape_prior_at_start: true  # each AAM's shape prior pulls towards its start (the 3D face's projection), not the mean shape, which shrank every expression towards neutral (rig-2cam, fast: landmarks 1.53 -> 1.38 px; the fitted mouth widens by 74-81 % of a smile's true widening, was 49-54 %)
      joint_shape_prior_scale: 0.1  # [0, 1]: the AAM shape prior's pull in the passes after the rigid one, as a fraction of the trained prior (the rigid pass keeps it whole): those AAMs resume from the last pass's fits, where the prior only holds each view's shape short of the expression the image shows; fast, side by side with 1: goal shapes' error / true mean rig-2cam 0.357 -> 0.335, 4-camera ring 0.636 -> 0.567 (min r 0.73 -> 0.83, rotation median 1.30 -> 1.18 deg), held-out faces 0.473 -> 0.474, 0.368 -> 0.355, 0.472 -> 0.453, neutral off-weight within 0.02; 0.03 within 0.01 of it, 0 let the ring's neutral frames reach 0.131
      weak_landmarks: [60, 61, 62, 63, 64, 65, 66, 67]  # iBUG-68 landmarks the weights' 3D fit trusts less: the inner lip contour, the AAM's weakest evidence (a diagnostic with the true 2D landmarks everywhere else: the AAM's inner lips alone left rig-2cam's pucker an error of 0.75 x its true mean and a neutral frame at 0.25); the rigid pass never uses them, the AAM constraint still ties them
      weak_landmark_weight: 0.5   # [0, 1]: their weight wherever the weights are fitted (the passes after the rigid one, the acquisition's kept fit), relative to 1; fast, side by side with 1: goal shapes' error / true mean rig-2cam 0.335 -> 0.311 (pucker 0.60 -> 0.55, brows 0.47 -> 0.42), 4-camera ring 0.567 -> 0.547, held-out faces 0.474 -> 0.455, 0.355 -> 0.325, 0.453 -> 0.448, neutral off-weight within +0.013 (at most 0.141), rotation within 0.02 deg; 0.4 / 0.6 within 0.01 of it; 0 (the mid-lip points only) gave rig-2cam 0.277 but one held-out face's neutral frames 0.195
      neutral_calibration_frames: 8  # the first this many tracked frames are taken as the neutral face (fitted so: weights held at 0, the pose alone to rigid_landmarks), and the model's landmarks move to where the AAMs put them (0: never); fast, with max_disagreement 0.08: rig-2cam rotation 1.34 / 7.7 -> 0.86 / 7.3 deg, position 2.7 -> 1.5 mm; 4-camera ring 2.45 / 8.2 -> 1.56 / 5.1 deg, 3.8 -> 2.7 mm
      neutral_calibration_max_offset_m: 0.005  # longest offset of one landmark, metres (the rig's are 0.1-1.6 mm)
      neutral_calibration_ridge: 0.3  # Tikhonov weight on an offset, relative to its data term's mean curvature, unitless: with the calibration frames fitted as neutral and the offsets' rigid motion taken out, fast rig-2cam / ring: 0.1 rotation 0.93 / 1.36 deg, neutral off-weight 0.116 / 0.095; 0.3 1.03 / 1.32 deg, 0.122 / 0.078; 1.0 1.20 / 1.67 deg
      person_appearance_blend: 0.5  # the face's own appearance for the AAM, from the straight-on calibration views (configs/avatar-replay.yaml); on this ring no calibration view is within 14 deg, so it keeps the generic AAM (0.9 let views 25 deg off in: rotation median 1.32 -> 1.55 deg)
      person_appearance_min_facing_cos: 0.97  # cosine, ~14 deg
      free_shapes: [browDown_L, browDown_R, browInnerUp_L, browInnerUp_R, eyeBlink_L, eyeBlink_R, eyeSquint_L, eyeSquint_R, jawOpen, mouthFunnel, mouthPucker, mouthSmile_L, mouthSmile_R]  # the weights the fit may move: the shapes the AAM's training renders show (configs/aam-training-renders.yaml expressions.groups); the rest stay 0, since a shape the 2D model never saw only soaks up its errors (rig-2cam, fast: mouthPucker r 0.06 -> 0.92 against the 24 before)
      max_disagreement_rel_iod: 0.08  # a view whose AAM is further from the 3D face than this (RMS, fraction of the eye-corner distance) is not used; with the neutral calibration, 0.12 let one glitching view (11.6 px off) start a slide (rig-2cam, fast: 20 views lost)
      max_step_deg: 6             # a fit turning further from the prediction than this per frame slipped, degrees
      max_step_m: 0.02            # ... or moving further than this per frame, metres
      min_facing_cos: 0.17        # a fit facing away from every camera (cosine) slipped
      view_min_facing_cos: 0.5     # a camera seeing the face turned further than this (cosine, 60 deg) is not fitted: the AAM is trained to ~45 deg, and beyond it follows the 3D face and drags the pose
      view_full_facing_cos: 0.77   # ... and counts fully in the 3D fit only within this (cosine, 40 deg), fading in between; 4-camera ring, fast: rotation median 3.32 -> 2.50 deg, max 25.9 -> 11.6
      coast_frames: 8             # frames the prediction carries a face no view fits before the cascade searches again
      verify_every_frames: 15       # frames between checks of a tracked face against the cascade (0: never): the AAMs follow the 3D face, so a face that slid off the head passes every other test; it runs beside tracking, costing no drops; loaded realtime rig-2cam, 6 runs: landmark medians 2.1-6.7 px with it and the coarser start after gaps, 3-56 px (3 runs) with neither
      verify_max_offset_rel: 0.35   # lost if the cascade finds faces but none centred within this of the projected face, fraction of the detection's width
      verify_min_facing_cos: 0.77   # ... or finds it there while the fit turns further than this (cosine, ~40 deg) from that camera: a frontal detection looks at the camera
      velocity_damping: 0.8       # fraction of the last frame-to-frame motion the prediction extrapolates, [0, 1]
      weight_velocity_damping: 0.5 # the same for the expression weights a frame starts from (the AAMs' projection, the weights the rigid pass holds), [0, 1]: a blink under way no longer tilts the rigid pass (rig-2cam, fast: rotation 1.42 / 8.3 -> 1.34 / 7.7 deg; 0.8 lost one ring frame, 1.0 a 9.8 deg ring maximum)
      reacquire_start_level: 1    # AAM level a view restarts at after a frame without a fit
    max_gap_frames: 3             # re-detect a camera whose last tracked frame is further back than this
    fit_failure_residual_rms: 1.0 # normalised appearance units: a tracked fit above it is re-detected (rig renders fit at 0.7-0.95; 0.75 lost half the frames)
  model:                          # the head model (the avatar's face): the rig's face (configs/rig-4cam-wide.yaml rig.face, rig.seed)
    model: auto                   # auto (ict when the datasets exist, else procedural) | ict | procedural
    points: 150000                # surfels of the head model, [1000, 5e6]
    imm_image: 33-1m              # IMM photo (frontal, neutral) that colours the face
    texture_px: 1024              # UV texture edge, pixels, [128, 4096]
    identity: 8                   # ICT identity shape 0 ... 9, -1 = the generic face
    identity_weight: 3.0          # its weight, unitless (configs/rig-4cam-wide.yaml)
    seed: 11                      # surfel sampling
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
  avatar:
    enabled: true
    fit_from: world               # world: fused 3D landmarks (2+ cameras) | pixels: the first tracked camera's 2D landmarks
    ignore_ibug: [2, 3, 4, 5, 11, 12, 13, 14]  # left out of the fit: the jaw's sides; the chin (iBUG 6-10) stays, since it tells jawOpen from mouthFunnel, which open the lips alike (4-camera ring, fast, with sparsity 0.05: rotation 1.56 / 5.1 -> 1.40 / 4.0 deg)
    identity: -1                  # ICT identity shape 0 ... 9 for the avatar's face, -1 = pipeline.model.identity (set there: one face, named once)
    identity_weight: 1.0          # its weight, unitless
    fit:                          # stages/avatar/expression_fitter.h
      regularization: 0.2         # Tikhonov weight on |w|^2, relative to the landmarks' data term, unitless: 0.4 while an open jaw's tilted pose raised the brows on neutral-looking frames; with the rigid landmarks weighed by the predicted expression (rigid_expression_scale_m), fast, 0.4 / 0.3 / 0.2 / 0.15: goal shapes' error / true mean 0.754 / 0.735 / 0.710 / 0.702 (smiles 0.49 / 0.63 -> 0.37 / 0.50 at 0.2), neutral off-weight 0.068 / 0.079 / 0.092 / 0.103, min r 0.74 / 0.74 / 0.74 / 0.72; realtime, two runs each: 0.795-0.798 -> 0.757, neutral 0.067-0.069 -> 0.107
      sparsity: 0.07              # sparsity prior (L1 on w >= 0), a dead zone in weight units (configs/avatar-replay.yaml); with the chin, ring fast: goal shapes' error / true mean 0.81 -> 0.76, neutral off-weight 0.135 -> 0.104, position 2.7 -> 2.2 mm (at 0.05); 0.07 as there: 0.760 -> 0.766, neutral 0.078 -> 0.068
      temporal_smoothing: 0.15    # weight on |w - w_prev|^2, same units: trades jitter for lag; with the person's appearance, fast, 0.3 -> 0.15: rig-2cam neutral off-weight 0.126 -> 0.117 (the lag at a pucker's and a brow raise's ends is most of it), goal shapes 0.431 -> 0.427; held-out textures 0.577 -> 0.565 (IMM 33) and 0.679 -> 0.658 (IMM 33 + identity 8); 0.05 and 0 gain no more
      relaxed_min_weight: 0.15    # weight units, [0, 1] (0: off): the shapes the fit puts at or above this are fitted again with relaxed_penalty_scale of the Tikhonov and sparsity terms on them, the rest held (a relaxed lasso; configs/avatar-replay.yaml); the ring's regularization shrinks harder, so the threshold is lower: fast, side by side with 0 at scale 0.25, 0.3 / 0.2 / 0.15: goal shapes' error / true mean 0.710 -> 0.664 / 0.636 / 0.602, neutral off-weight 0.092 -> 0.106 / 0.086 / 0.128, min r 0.74 -> 0.74 / 0.73 / 0.65 (then 0.2); with the output refit below, side by side with 0.2: 0.499 -> 0.473 (brows 0.61 / 0.72 -> 0.55 / 0.63, min r 0.83 -> 0.84), neutral 0.097 -> 0.121 (frames 288-299), realtime 0.555 -> 0.527 twice, neutral 0.108 -> 0.109
      relaxed_penalty_scale: 0.25  # the fraction of the regularization and sparsity terms the refit keeps, [0, 1]
      output_prior_scale: 0.0     # [0, 1] (1: off): the weights shown (the avatar, the metrics) are the relaxed refit's support fitted once more at its pose with this fraction of every prior on it (0: least squares there, the relaxed lasso's estimate); the fit the tracker starts its next frame from keeps the priors; fast, side by side with 1: goal shapes' error / true mean rig-2cam 0.311 -> 0.230 (brows 0.42 -> 0.25), 4-camera ring 0.547 -> 0.499, held-out faces 0.455 -> 0.403, 0.325 -> 0.239, 0.448 -> 0.394, neutral off-weight, landmarks and pose unchanged; 0.25 / 0.5 gave 0.255 / 0.279 on rig-2cam; frame-to-frame jitter of the shown weights 1.2-1.6x
      iterations: 20              # most alternations / LM iterations per frame
      tolerance: 0.0001           # stop when no weight moves more than this, unitless
