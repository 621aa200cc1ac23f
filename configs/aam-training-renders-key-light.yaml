# Training images of the hard-light benchmark's 68-point AAMs (issue 25),
# the ones `facestream eval illumination` trains by default
# (configs/eval-illumination.yaml illumination.render_trained; rendered into
# its renders_dir once). configs/aam-training-renders-hard-light.yaml with
# lighting.hard.fraction 0: the live model's mild key lights only, and the
# split that holds the benchmark's faces out (ICT identities 1, 4, 7;
# IMM persons 3, 14, 33; `eval illumination` rejects a split or a renders
# directory that has them).
#
# Why key lights only (README "Hard light"): hard lamps in training make the
# intensity AAM itself hold under hard light, so the ratio to intensity that
# the paper claims (≤ 0.5) is measured only when the training lights are
# mild. With these renders dog_lcn (configs/aam.yaml: σ 0.6 at the finest
# level, 1 at the coarse one) is at 0.48 / 0.41 × intensity (seeds 25 / 26)
# and holds to its frontal fit in 90 / 93 % of the stills.
aam_renders:
  seed: 1                       # every random draw: faces, poses, expressions, lights
  count: 400                    # images
  renders_per_face: 10          # images of one face before the next face is drawn (a face takes ~1-2 s to build)
  identity_weight_min: 1.0      # |ICT identity weight| drawn in [min, max], sign at random, unitless (1 moves the landmarks ~1 mm)
  identity_weight_max: 3.0
  split:
    train_identities: [0, 2, 3, 5, 6]            # ICT identity shapes drawn from
    held_out_identities: [1, 4, 7, 8, 9]         # never drawn; 1, 4, 7: the benchmark's faces; 8: rig-4cam-wide's
    train_imm_persons: [2, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30]
    held_out_imm_persons: [1, 3, 14, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40]   # 3, 14, 33: the benchmark's faces
    imm_photo_type: 1           # IMM photo that colours the face: 1 = frontal, neutral, diffuse light
  pose:                         # uniform in +-, about the head pivot
    yaw_deg: 45
    pitch_deg: 20
    roll_deg: 10
    sway_m: 0.02                # pivot shift in x and y, metres
  expressions:
    groups:                     # ARKit shapes; '+' drives shapes with one weight
      - jawOpen
      - mouthSmile_L+mouthSmile_R
      - mouthSmile_L
      - mouthSmile_R
      - mouthPucker
      - mouthFunnel
      - browInnerUp_L+browInnerUp_R
      - browDown_L+browDown_R
      - eyeBlink_L+eyeBlink_R
      - eyeBlink_L
      - eyeSquint_L+eyeSquint_R
    max_active: 3               # groups active per image, uniform in 0 ... max_active
    weight_min: 0.2             # an active group's weight, uniform in [min, max], unitless
    weight_max: 1.0
  lighting:                     # linear light, uniform in [min, max]
    ambient_min: 0.2
    ambient_max: 0.5
    key_intensity_min: 0.4
    key_intensity_max: 1.0
    key_azimuth_deg: 60         # key light direction about the vertical axis, +- degrees from the camera
    key_elevation_min_deg: -15  # and above the horizontal, degrees
    key_elevation_max_deg: 50
    hard:                       # instead of ambient + key: one lamp with cast shadows (the benchmark's light model)
      fraction: 0.0             # of the renders, [0, 1]; 0 = the live model's mild key lights only
      ambient_min: 0.03         # linear light
      ambient_max: 0.15
      intensity_min: 0.8        # linear light on a surface facing the lamp
      intensity_max: 1.3
      azimuth_deg: 135          # lamp direction about the vertical, +- degrees from the front
      elevation_min_deg: -45    # and above the horizontal, degrees
      elevation_max_deg: 90
rig:                            # the rig's camera, face sampling and sensor (configs/rig-2cam.yaml)
  seed: 1                       # sensor noise and surfel sampling
  cameras:
    layout: ring                # one camera in front of the head
    count: 1
    width_px: 640
    height_px: 480
    fov_y_deg: 36               # vertical field of view, degrees
    distance_m: 0.55            # from the head pivot, metres
    height_m: 0.03              # above the pivot, metres
    distortion: [-0.08, 0.02, 0.0, 0.0, 0.0]   # OpenCV k1 k2 p1 p2 k3
  face:
    model: ict                  # the ICT face (identity and IMM photo drawn per face from aam_renders.split)
    points: 150000              # surfels bound to the mesh
    texture_px: 1024            # UV texture edge, pixels
  noise:                        # on 8-bit values: sigma^2 = read_sigma^2 + shot_gain * value
    read_sigma: 1.5
    shot_gain: 0.06
