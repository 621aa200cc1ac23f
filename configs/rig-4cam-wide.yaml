# Virtual capture rig, the hard case: `facestream rig configs/rig-4cam-wide.yaml --out DIR`.
# Four calibrated cameras on a ring, 640x480 at 30 fps, ten seconds of a face
# outside the AAM training split (replay/RIG.md, "Training renders and the
# split": ICT identity 8 coloured from IMM person 33, both held out), turning
# further (yaw +-40 deg, pitch +-15 deg) and talking like configs/rig-2cam.yaml,
# under other light. Units are in the key names.
rig:
  duration_s: 10
  fps: 30
  seed: 11                      # noise and surfel sampling
  video_codec: utvideo          # utvideo | ffv1: lossless; UT Video decodes ~5x faster (3 vs 17 ms a frame), FFV1 has per-frame CRCs
  cameras:
    layout: ring                # stereo | ring
    count: 4
    width_px: 640
    height_px: 480
    fov_y_deg: 36               # vertical field of view, degrees
    distance_m: 0.6             # camera centres from the head pivot, metres
    baseline_m: 0.12            # stereo layout only
    ring_span_deg: 80           # first to last camera, degrees: cameras at -40, -13.3, 13.3, 40 deg
    height_m: 0.05              # camera centres above the pivot, metres
    distortion: [-0.1, 0.03, 0.0, 0.0, 0.0]   # OpenCV k1 k2 p1 p2 k3
  face:
    model: auto                 # auto (ict when the datasets exist, else procedural) | ict | procedural
    points: 150000              # surfels bound to the mesh
    imm_image: 33-1m            # IMM photo (frontal, neutral) that colours the face: person 33, held out of training
    texture_px: 1024            # UV texture edge, pixels
    identity: 8                 # ICT identity shape 0 ... 9 (-1 = the generic face): 8, held out of training
    identity_weight: 3.0        # its weight, unitless, [-5, 5]: the PCA modes are small (1 moves the landmarks ~1 mm)
  motion:                       # head pose: amplitude * sin(2 pi t / period)
    yaw_deg: 40
    yaw_period_s: 6.5
    pitch_deg: 15
    pitch_period_s: 4.7
    roll_deg: 6
    roll_period_s: 8.3
    sway_m: 0.025
    sway_period_s: 5.9
  expressions:                  # raised-cosine pulses of ICT/ARKit shapes
    - {shape: jawOpen, start_s: 0.4, length_s: 1.4, weight: 0.9}
    - {shape: mouthSmile_L, start_s: 1.9, length_s: 1.8, weight: 0.8}
    - {shape: mouthSmile_R, start_s: 1.9, length_s: 1.8, weight: 0.8}
    - {shape: browInnerUp_L, start_s: 3.5, length_s: 1.4, weight: 0.9}
    - {shape: browInnerUp_R, start_s: 3.5, length_s: 1.4, weight: 0.9}
    - {shape: mouthPucker, start_s: 4.9, length_s: 1.3, weight: 1.0}
    - {shape: jawOpen, start_s: 6.3, length_s: 1.5, weight: 0.7}
    - {shape: mouthFunnel, start_s: 6.3, length_s: 1.5, weight: 0.7}
    - {shape: eyeSquint_R, start_s: 7.9, length_s: 1.1, weight: 0.8}
    - {shape: mouthSmile_R, start_s: 8.1, length_s: 1.6, weight: 0.9}
  blink_interval_s: 2.7         # eyeBlink_L/R pulses of 0.25 s from t = 1 s; 0 = none
  lighting:                     # linear light
    ambient: 0.3
    key_intensity: 0.8
    key_drift_deg: 45           # key light swings about the vertical axis
    key_period_s: 6.0
    dim_start_s: 5.0            # ambient and key dip to dim_factor and back over this span
    dim_end_s: 6.5
    dim_factor: 0.5
    spot_start_s: 2.5           # hard spot light on (switches abruptly)
    spot_end_s: 4.5
    spot_intensity: 1.4
    spot_cone_deg: 10           # half angle; the edge is 0.4 degrees wide
    spot_sweep_deg: 16          # the cone's axis sweeps this far across the face
  noise:                        # on 8-bit values: sigma^2 = read_sigma^2 + shot_gain * value
    read_sigma: 1.8
    shot_gain: 0.07
