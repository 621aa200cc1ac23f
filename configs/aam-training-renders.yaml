# Training images for a 68-point (iBUG) AAM:
#   facestream aam render-training configs/aam-training-renders.yaml --out out/aam/renders
#   facestream aam train --variant intensity --images out/aam/renders --shape-retained-variance 0.998 --out out/aam/rig68-intensity.model
# Single renders of the virtual rig's face (replay/RIG.md, "Training renders and
# the split"): ICT identity shapes coloured from IMM photos, at random head
# poses, sparse ARKit expression mixes and key lights, with the rig's lens
# distortion and sensor noise; NNNNN.pts holds the 68 projected landmark
# vertices. Units are in the key names.
#
# The split. No test face or test texture may appear in training:
#  - configs/rig-2cam.yaml shows the generic ICT face coloured from IMM 01-1m:
#    IMM person 01 is held out entirely (all six photos);
#  - configs/rig-4cam-wide.yaml shows ICT identity 8 coloured from IMM 33-1m;
#  - so training uses ICT identities 0-6 and IMM persons 02-30; identities
#    7-9 and persons 01 and 31-40 are held out for test faces.
#  - `facestream aam eval` cross-validates on IMM by person (4 folds over all
#    40): persons 02-30 are test subjects in some fold there, so these renders
#    must not be added to an `aam eval` fold that tests on the same person
#    (renders.csv names each render's IMM photo).
aam_renders:
  seed: 1                       # every random draw: faces, poses, expressions, lights
  count: 400                    # images
  renders_per_face: 10          # images of one face before the next face is drawn (a face takes ~1-2 s to build)
  identity_weight_min: 1.0      # |ICT identity weight| drawn in [min, max], sign at random, unitless (1 moves the landmarks ~1 mm)
  identity_weight_max: 3.0
  split:
    train_identities: [0, 1, 2, 3, 4, 5, 6]      # ICT identity shapes drawn from
    held_out_identities: [7, 8, 9]               # never drawn; a training identity listed here is an error
    train_imm_persons: [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30]
    held_out_imm_persons: [1, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40]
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
