# Rig calibration: facestream calibrate configs/calibrate.yaml --out calib.yaml [--sequence DIR] [--report F.json]
# Intrinsics (fx fy cx cy, distortion k1 k2 p1 p2 k3) of every camera and the
# pose of every camera relative to cam0, from synchronised views of a planar
# board (stages/capture/include/facestream/capture/rig_calibration.h). The
# output is a sequence.yaml-format file (replay/FORMAT.md) that
# `pipeline.source.calibration` of `facestream run` reads directly; the RMS
# reprojection errors are in its header comments and in --report.
# Units are in the key names.
calibrate:
  source:
    kind: sequence              # sequence (a recording) | v4l2 (live cameras of capture_config)
    # sequence: a recorded sequence of board views (`facestream rig
    # configs/rig-calibration-board.yaml --out DIR`, or `facestream record`);
    # --sequence DIR replaces it (and selects kind sequence).
    sequence: out/calibration-board
    frame_step: 1               # sequence: use every Nth frame of cam0 (a 30 fps recording of a slowly moved board: ~15)
    # Both kinds: a view's frames lie within this many milliseconds of each
    # other (sequence: the nearest frame of each camera to cam0's). Free-running
    # live cameras differ by up to a frame period: hold the board still.
    sync_tolerance_ms: 20
    # v4l2: the cameras of this file's `capture:` section; a view every
    # grab_interval_s seconds when the board is seen by every camera, until
    # `views` views or timeout_s seconds (Ctrl-C calibrates with what it has).
    capture_config: configs/capture.yaml
    grab_interval_s: 2
    views: 20
    timeout_s: 600
  board:                        # must describe the printed board (same keys as the rig's board scene)
    type: chessboard            # chessboard | charuco
    squares_x: 9                # squares, not inner corners (9 x 6 squares = 8 x 5 corners)
    squares_y: 6
    square_size_m: 0.02         # measure the print: the scale of every translation follows from it
    # marker_size_m: 0.015      # charuco only: marker edge, metres
    # dictionary: DICT_4X4_50   # charuco only: cv::aruco predefined dictionary
  detection:
    # cv::findChessboardCornersSB flags: normalize_image, exhaustive, accuracy.
    # accuracy (upsampling) costs 3x and gains nothing measurable once
    # refine_window_rel refines the corners (0.0355 vs 0.0357 px median on the
    # virtual board); exhaustive only helps hard images.
    chessboard_flags: [normalize_image]
    charuco_min_markers: 2      # markers next to a ChArUco corner needed to interpolate it (1 or 2)
    min_corners_per_view: 8     # views with fewer corners are not used
    # cv::cornerSubPix on every corner, half window = this fraction of the local
    # square size in pixels (ChArUco: also clear of the markers); 0 = off.
    # OpenCV 4.6 leaves ChArUco corners ~0.5 px off and SB corners ~0.1 px scattered.
    refine_window_rel: 0.4
  min_views: 10                 # per camera, and shared by each camera with cam0; fewer is an error
  max_views: 40                 # views per solve, spread evenly over the recording (the solve grows with views^2)
  max_view_rms_px: 1.0          # views whose own RMS reprojection error is above are dropped and the camera solved again; 0 = keep all
  # Corners whose reprojection error after the first solve exceeds this
  # multiple of the camera's RMS are dropped before the second (0 = keep all);
  # with Gaussian corner noise 3 drops one good corner in 8,000.
  max_corner_error_rel: 3
  # cv::calibrateCamera flags: fix_k1, fix_k2, fix_k3, zero_tangent_dist,
  # fix_principal_point, fix_aspect_ratio. fix_k3: a board that does not fill
  # the image cannot separate k3 from k1/k2.
  flags: [fix_k3]
