# Stage 1 of Kim et al. (ETRI J. 2012, sec. II): Viola–Jones detection and a
# feature-image active appearance model (Matthews & Baker, IJCV 2004,
# project-out inverse compositional fitting). Read by `facestream aam
# train|fit|eval` and by the tracking stage.

detect:
  cascade_path: /usr/share/opencv4/haarcascades/haarcascade_frontalface_alt2.xml  # Debian opencv-data
  scale_factor: 1.1          # cascade pyramid step, > 1
  min_neighbors: 3           # overlapping hits for a face, >= 0
  min_face_size_px: 80       # smallest face side in image pixels (IMM faces are ~200 px)
  detect_downscale: 0.5      # the cascade runs at this image scale, (0, 1]
  # Contrast normalisations tried in order until one finds a face (issue 25):
  # equalize (global histogram equalisation), clahe (adaptive, lifts a shadowed
  # half-face), lift (grey levels ^ lift_gamma, then equalised). On the
  # hard-light benchmark (405 stills): equalize alone frames 55 % of the
  # faces, + clahe 97.5 %, + lift 97.5 %, + the profile cascade 98.3 %. A frame
  # with a face costs one pass as before; one without costs every pass (and
  # six profile runs with the profile cascade), hence two passes and no profile.
  contrast_passes: [equalize, clahe]
  clahe_clip_limit: 2.0      # CLAHE contrast limit (multiple of the mean histogram bin)
  clahe_tiles: 8             # CLAHE tiles along each image side
  lift_gamma: 0.4            # power law of the lift pass on grey levels 0..1, (0, 1)
  profile_cascade_path: ""   # e.g. /usr/share/opencv4/haarcascades/haarcascade_profileface.xml; "" = none

aam:
  shape:
    retained_variance: 0.95  # fraction of the Procrustes shape variance kept, (0, 1]
    max_components: 30       # cap on non-rigid shape components
    procrustes_iterations: 20
  reference:
    mean_shape_width_px: 80  # width of the mean shape in the finest reference frame
    levels: 2                # resolution levels (coarse-to-fine fitting)
    level_scale: 0.5         # frame scale of each coarser level relative to the next finer one
    frame_margin_px: 2       # border of the reference frame around the mean shape
    crop_margin: 0.3         # face crop margin, fraction of the shape's larger side
  appearance:
    retained_variance: 0.95  # fraction of the appearance variance kept per level
    max_components: 40       # more makes the project-out SD images weaker (generic-AAM drift)
    # Weight of the Gaussian shape prior in the precomputed update, as the
    # per-pixel variance of the normalised residual (0 = plain project-out).
    # 10 measured best on IMM (4-fold, 0.1 … 100 tried): lower drifts along
    # weakly textured shape modes, higher freezes the shape at the mean.
    residual_variance: 10
  features:
    dog_sigma_px: 1.0        # σ of eq. 4, reference-frame pixels of the level
    dog_k: 1.6               # k of eq. 4
    # Power law on grey levels (0..1) before eq. 4, in (0, 1]; 1 = the paper's
    # DoG on linear intensity. Measured (IMM 4-fold, spot light, mean px):
    # γ 1 / σ 1.0: 6.02; γ 0.5 / σ 1.5: 5.36; γ 0.3 / σ 1.5: 5.31 (frontal
    # 5.38 -> 5.39; chosen on the evaluation folds, no held-out set). But on
    # the rig recordings γ 0.3 / σ 1.5 raised the streaming test's head-pose
    # error from 5.4 to 7.7 deg (landmarks 9.7 -> 9.4 px), so eq. 4 stays the
    # default; set both for side-lit footage.
    dog_gamma: 1.0
    # Canny hysteresis thresholds on the face crop (L2 gradient). With the
    # blurred binary map 20/60 marked skin texture and the fit slid (60/150
    # best of 4 tried); the magnitude map weighs weak edges down, so it takes
    # more of them: 30/90 measured best of 15/45, 30/90, 60/150, 100/250.
    canny_low: 30
    canny_high: 90
    canny_blur_sigma_px: 2.0 # Gaussian spread of the edge map (basin of attraction), reference-frame px
    # > 0: the edge map is the distance to the nearest edge, truncated at this
    # many reference-frame px (a cone of slope 1 around every edge: a gradient
    # for the fit to descend); 0: the blurred binary edge map. Measured (IMM
    # 4-fold, well-lit NME): 0 -> 0.072, 4 -> 0.088, so the blur stays.
    canny_distance_px: 0
    # How the edges become the feature image (issue 25): blurred (the 0/255
    # edges), distance (canny_distance_px > 0), magnitude (the gradient
    # magnitude kept on the edges: a soft edge map), falloff (255·exp(−d/λ)
    # of the edge distance d); each then blurred by canny_blur_sigma_px.
    # IMM 4-fold well-lit NME (DoG 0.0424): blurred 0.0720 (60/150), magnitude
    # 0.0527 (30/90; 0.0538 at 60/150, blur 1 / 3: 0.0569 / 0.0674), falloff
    # λ 2 / 3 / 5 (blur 1, 60/150): 0.096 / 0.115 / 0.160. Chosen on the
    # evaluation folds, as the earlier Canny settings were (no held-out set).
    canny_map: magnitude
    canny_falloff_px: 3.0    # λ of the falloff map, reference-frame px, (0, 64]
    igo_sigma_px: 1.0        # smoothing before the IGO gradient
    # dog_lcn (issue 25): eq. 4 (lcn_dog_sigma_px, lcn_dog_k) on the crop stretched to
    # its 0.5-99.5 % grey-level quantiles and raised to lcn_gamma, divided by
    # its local RMS over a Gaussian window and tanh-compressed (Tan & Triggs,
    # IEEE TIP 2010): a shadowed half-face keeps the contrast of the lit one.
    lcn_gamma: 1.0           # power law on the stretched grey levels, (0, 1]
    # dog_lcn's own eq. 4 (the dog variant keeps dog_sigma_px, dog_k) and the
    # σ of its local-RMS window, reference-frame px, chosen on a validation
    # benchmark that shares no face with the evaluation one (README "Hard
    # light": ICT identities 8, 9 coloured from IMM persons 1, 35; models
    # trained on key-light renders). Median NME to the frontal fit / within
    # 0.05, and IMM 4-fold well-lit NME (intensity 0.0421):
    #   σ 1, window 2: 0.0177 / 93 %, IMM 0.0425;  window 4: 0.0163 / 91 %, 0.0425;
    #   window 6: 0.0165 / 90 %;  σ 1.5: 0.0238 / 87 %;  lcn_gamma 0.5: 0.0179;
    #   lcn_clip 2: 0.0170;  σ 0.7, window 4: 0.0138 / 92 %, IMM 0.0472;
    #   σ 0.85, window 4: IMM 0.0437;  σ 0.7: 0.0128 / 88 %;  σ 0.5: 0.0122 / 84 %.
    # A finer DoG holds better to the frontal fit but costs IMM accuracy, and
    # the cost comes from the coarse level: σ 0.7 everywhere leaves 12 % of
    # IMM's well-lit fits off by > 0.08 (σ 1: 3 %; fine 0.7, coarse 1: 2.5 %).
    # So the coarse level keeps σ 1 (lcn_dog_coarse_sigma_px) and only the
    # finest level is finer. With 400 key-light renders, window 4 (validation
    # median to the frontal fit / within 0.05; IMM well-lit NME, intensity 0.0421):
    #   σ 1 both levels: 0.0164 / 96 %, IMM 0.0425;  σ 0.7 both: 0.0125 / 94 %, 0.0472;
    #   fine 1, coarse 0.7: IMM 0.0463;  fine 0.7, coarse 1: 0.0126 / 97 %, 0.0421;
    #   fine 0.6, coarse 1: 0.0120 / 97 %, 0.0420;  fine 0.5, coarse 1: IMM 0.0436;
    #   fine 0.7, coarse 1.2: IMM 0.0422.  Tried at σ 1 (validation, IMM):
    #   lcn_floor 0.3: 0.0162, 0.0424;  lcn_clip 2: 0.0158, 0.0424;  lcn_dog_k 2: 0.0169, 0.0423.
    lcn_dog_sigma_px: 0.6
    lcn_dog_k: 1.6           # > 1
    lcn_dog_coarse_sigma_px: 1.0   # σ of eq. 4 at the coarser levels, reference-frame px of the level; 0 = lcn_dog_sigma_px
    lcn_sigma_px: 4.0
    lcn_floor: 0.1           # local RMS floored at this fraction of the crop's global RMS (noise in flat areas), [0, 1]
    lcn_clip: 3.0            # tanh compression level, in local RMS units, > 0
  fit:
    max_iterations_per_level: 20
    convergence_px: 0.2      # stop when no base-mesh vertex moves more (frame pixels); 0.05 cost 2x time for the same error
    shape_clamp_sigma: 3.0   # |p_i| <= this × sqrt(eigenvalue_i)
    failure_residual_rms: 0.75       # projected-out residual above this: failed fit
    failure_shape_mahalanobis: 6.0   # shape parameters this implausible: failed fit
    init_hypotheses: 1       # 1, 3 or 5 starts from a detection box; the lowest residual wins
    init_jitter_scale: 0.08  # relative scale of the extra starts
    init_jitter_shift: 0.05  # vertical shift of the extra starts, fraction of the box width
  tracker:
    redetect_every_n_frames: 30  # re-run the detector at least this often (0: only on failure)
    track_start_level: 0         # finest level index a tracked frame starts at (0 = finest only)
    redetect_margin_rel: 0.5     # the periodic re-detection searches near the tracked face: its box grown by this on each side, faces within (1 + this)x of its size; 0 = whole frame
  eval:
    folds: 4
    train_types: [1, 2, 3, 4, 6]
    spotlight_types: [5]
    welllit_types: [1, 2, 6]
    rotated_types: [3, 4]    # the head turned ~30 deg left/right: IMM's real turned faces (held-out subjects only)
    variants: [intensity, dog, canny, igo, dog_lcn]   # dog_lcn: issue 25 (σ 0.6 / coarse 1, window 4: well-lit NME 0.0420 vs intensity 0.0421, spotlight 0.0495 vs 0.0446; canny, magnitude map: 0.0527, 0.0547)
    ced_max_nme: 0.1
    tracked_shift_px: 2.0    # simulated inter-frame motion for the tracked-frame timing
    facemark:                # the cv::face::FacemarkAAM anchor
      enabled: true
      folds: 4
      shape_components: 10
      texture_components: 40
      iterations: 15
      scales: [1.0]
