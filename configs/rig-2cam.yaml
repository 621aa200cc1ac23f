# Virtual capture rig: `facestream rig configs/rig-2cam.yaml --out DIR`.
# A calibrated stereo pair, 640x480 at 30 fps, ten seconds of an expressive
# ICT FaceKit face coloured from an IMM photograph (replay/RIG.md), with head
# motion, expressions, blinks, drifting key light, a dimming, a hard spot
# light, lens distortion and sensor noise. Units are in the key names.
rig:
  duration_s: 10
  fps: 30
  seed: 7                       # noise and surfel sampling
  video_codec: utvideo          # utvideo | ffv1: lossless; UT Video decodes ~5x faster (3 vs 17 ms a frame), FFV1 has per-frame CRCs
  cameras:
    layout: stereo              # stereo | ring
    count: 2
    width_px: 640
    height_px: 480
    fov_y_deg: 36               # vertical field of view, degrees
    distance_m: 0.55            # camera centres from the head pivot, metres
    baseline_m: 0.12            # stereo baseline, metres
    ring_span_deg: 90           # ring layout only: first to last camera, degrees
    height_m: 0.03              # camera centres above the pivot, metres
    distortion: [-0.08, 0.02, 0.0, 0.0, 0.0]   # OpenCV k1 k2 p1 p2 k3
  face:
    model: auto                 # auto (ict when the datasets exist, else procedural) | ict | procedural
    points: 150000              # surfels bound to the mesh
    imm_image: 01-1m            # IMM photo (frontal, neutral) that colours the face
    texture_px: 1024            # UV texture edge, pixels
    identity: -1                # ICT identity shape 0 ... 9, -1 = the generic face (the test face of the AAM split, replay/RIG.md)
    identity_weight: 1.0        # its weight, unitless, [-5, 5]
  motion:                       # head pose: amplitude * sin(2 pi t / period)
    yaw_deg: 22
    yaw_period_s: 7.0
    pitch_deg: 9
    pitch_period_s: 5.3
    roll_deg: 5
    roll_period_s: 9.1
    sway_m: 0.02
    sway_period_s: 6.1
  expressions:                  # raised-cosine pulses of ICT/ARKit shapes
    - {shape: jawOpen, start_s: 0.5, length_s: 1.6, weight: 0.8}
    - {shape: mouthSmile_L, start_s: 2.2, length_s: 2.0, weight: 0.9}
    - {shape: mouthSmile_R, start_s: 2.2, length_s: 2.0, weight: 0.9}
    - {shape: browInnerUp_L, start_s: 4.0, length_s: 1.5, weight: 1.0}
    - {shape: browInnerUp_R, start_s: 4.0, length_s: 1.5, weight: 1.0}
    - {shape: mouthPucker, start_s: 5.5, length_s: 1.4, weight: 0.9}
    - {shape: jawOpen, start_s: 7.0, length_s: 1.2, weight: 1.0}
    - {shape: mouthFunnel, start_s: 7.0, length_s: 1.2, weight: 0.6}
    - {shape: eyeSquint_L, start_s: 8.3, length_s: 1.2, weight: 0.8}
    - {shape: mouthSmile_L, start_s: 8.3, length_s: 1.5, weight: 0.7}
  blink_interval_s: 3.1         # eyeBlink_L/R pulses of 0.25 s from t = 1 s; 0 = none
  lighting:                     # linear light
    ambient: 0.35
    key_intensity: 0.75
    key_drift_deg: 35           # key light swings about the vertical axis
    key_period_s: 8.0
    dim_start_s: 6.0            # ambient and key dip to dim_factor and back over this span
    dim_end_s: 7.5
    dim_factor: 0.55
    spot_start_s: 3.0           # hard spot light on (switches abruptly)
    spot_end_s: 5.5
    spot_intensity: 1.6
    spot_cone_deg: 9            # half angle; the edge is 0.4 degrees wide
    spot_sweep_deg: 14          # the cone's axis sweeps this far across the face
  noise:                        # on 8-bit values: sigma^2 = read_sigma^2 + shot_gain * value
    read_sigma: 1.5
    shot_gain: 0.06
