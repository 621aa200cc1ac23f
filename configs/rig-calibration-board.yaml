# Virtual rig, calibration-board scene (replay/RIG.md, "Calibration boards"):
#   facestream rig configs/rig-calibration-board.yaml --out DIR
# renders board.views synchronised views of a planar chessboard through the
# stereo pair of configs/rig-2cam.yaml (same cameras, lens distortion and
# sensor noise), one view per frame, with the true calibration in
# DIR/sequence.yaml and the exact corner projections in DIR/ground_truth.jsonl.
#   facestream calibrate configs/calibrate.yaml --sequence DIR --out calib.yaml
# then recovers the calibration. A board scene has no face: the face keys of
# the rig section (duration_s, face, motion, expressions, lighting) are errors.
# Units are in the key names.
rig:
  fps: 2                        # one view every 0.5 s, like a live session grabbing a view every few seconds
  seed: 11                      # board poses and sensor noise
  cameras:
    layout: stereo              # stereo | ring
    count: 2
    width_px: 640
    height_px: 480
    fov_y_deg: 36               # vertical field of view, degrees
    distance_m: 0.55            # camera centres from the point they look at, metres
    baseline_m: 0.12            # stereo baseline, metres
    ring_span_deg: 90           # ring layout only
    height_m: 0.03              # camera centres above that point, metres
    distortion: [-0.08, 0.02, 0.0, 0.0, 0.0]   # OpenCV k1 k2 p1 p2 k3
  noise:                        # on 8-bit values: sigma^2 = read_sigma^2 + shot_gain * value
    read_sigma: 1.5
    shot_gain: 0.06
board:
  type: chessboard              # chessboard | charuco (then also marker_size_m, dictionary)
  squares_x: 9                  # 8 x 5 inner corners
  squares_y: 6
  square_size_m: 0.02           # 180 x 120 mm of squares
  margin_m: 0.015               # white paper around the squares, metres
  views: 20                     # synchronised poses = frames
  distance_min_m: 0.40          # board centre from the camera centroid along the mean optical axis, metres
  distance_max_m: 0.70
  tilt_max_deg: 40              # out-of-plane rotation about each board axis, +- degrees
  roll_max_deg: 30              # in-plane rotation, +- degrees
  coverage: 0.6                 # board centre within +- this fraction of the half field of view
  ink_level: 30                 # 8-bit grey of the black squares
  paper_level: 215              # 8-bit grey of the paper
  background_level: 110         # 8-bit grey behind the board
  supersampling: 4              # 4 x 4 samples per pixel (box filter: unbiased corner positions)
  blur_sigma_px: 0.5            # Gaussian optical blur, pixels; 0 = none
  edge_margin_px: 4             # the paper's corners stay this far inside every image, pixels
  max_view_angle_deg: 70        # every camera sees the printed side at most this obliquely, degrees
  max_pose_attempts: 2000       # random poses tried per view before the scene is declared impossible
