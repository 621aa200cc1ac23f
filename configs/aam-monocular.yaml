# The monocular 2D+3D AAM (Xiao et al., CVPR 2004, one camera) that
# `facestream aam eval` reports beside the 2D AAM variants (issue 21):
# stages/track/include/facestream/track/monocular_face_fitter.h. Read by
# `facestream aam eval --monocular-config` (default: this file).
monocular:
  focal_rel_diagonal: 1.0       # guessed pinhole focal length, in image diagonals (IMM's camera is unknown)
  constraint_weight: 1.0        # K of K*|s2D - P(s3D)|^2, dimensionless (1: meet the projection halfway per iteration)
  passes: 2                     # constrained AAM + 3D rounds per start
  restart_yaws_deg: [-40, -20, 0, 20, 40]  # extra starts from the 3D face turned to these yaws, degrees (+: to the image's right)
  restart_start_level: 1        # AAM level the restarts begin at
  restart_from_box: true        # the restarts also at the box's initial shape (a first fit that slid off the face takes its restarts with it); twice the starts
  rigid_landmarks: [27, 33, 36, 39, 42, 45, 48, 54]  # iBUG: the first pose fit's landmarks
  free_shapes: []               # expression shapes the 3D fit may use (ARKit names); [] = all 53
  ignore_ibug: []               # iBUG landmarks left untied; an IMM-58 model's jaw never is (spaced unlike iBUG 2-14: stages/track aam_model_links)
fit:                            # the 3D fit (ExpressionFitter; avatar.fit's keys)
  regularization: 0.001
  iterations: 20
  tolerance: 0.0001
face:                           # the 3D shape: the ICT FaceKit face at its 68 landmark vertices (rig.face's keys)
  model: ict
  identity: -1                  # -1: the generic face; 0-9 an ICT identity
  points: 1000                  # only its landmarks are used: few surfels
  texture_px: 128
eval:
  variants: [dog, igo]          # the 2D variants that get a 2D+3D row, "<variant>_2d3d"; [] = none
