# Point rendering: `facestream render`, `facestream view`, `facestream bench render`.
# Surface splatting after Botsch et al. 2005, splat radii by eq. 6 of Kim et al.
# 2012, compute path after Schütz et al. 2021. Units are in the key names.
render:
  egl_device_index: -1          # headless EGL device by index (EGL_EXT_platform_device); -1 = first hardware device, else 0
  radius:                       # eq. 6: r = h_l * h_g * r0
    r0_m: 0                     # base radius r0, metres; 0 = the cloud's mean nearest-neighbour distance
    h_g: 2.0                    # global factor h_g (unitless): how far disks overlap their neighbours
    h_l_min: 0.3                # clamp of the local factor h_l = d_nn / mean(d_nn) (unitless); a w = 0.5 sample sits at ~0.5 (0.6: every feature sample sized by the skin, Fig. 4 features -1.1 dB)
    h_l_max: 2.5
  splat:
    depth_offset_m: 0.0015      # epsilon, metres: visibility-pass offset; disks this close behind the front blend
    kernel: gaussian            # gaussian | quartic radial weight, both 0 at the disk rim
    kernel_sigma_rel: 0.45      # gaussian sigma relative to the disk radius (unitless)
  points:
    point_size_px: 2            # GL_POINTS baseline sprite edge, pixels
  compute:
    footprint_max_px: 12        # largest footprint radius a surfel is splatted over, pixels (0 = one pixel)
    point_splat_max_px: 2.5     # surfels up to this projected radius are one-pixel points blended by the 3x3 gather, pixels; 0 = off
    atomics: auto               # auto | 32 | 64: depth+index key width (64 needs GL_NV_shader_atomic_int64)
  culling:
    back_facing: false          # drop surfels facing away from the eye: only for oriented surfaces (mesh normals out of the body); off = two-sided
    back_facing_margin_cos: 0.1 # culled when cos(normal, to eye) < -this, unitless [0, 1]: edge-on silhouette surfels stay
  hole_fill:
    max_hole_px: 8              # holes up to this width are filled, pixels; wider stay visible; 0 = off
    depth_tolerance_m: 0.01     # a surface this far behind both sides of a gap is seen through a hole, metres
  shading:                      # deferred Phong
    light_direction_cam: [-0.35, -0.55, -1.0]   # towards the light, camera coords (OpenCV: x right, y down, z forward)
    ambient: 0.35
    diffuse: 0.70
    specular: 0.12
    shininess: 24               # Phong exponent
  output:
    clear_color_rgb: [255, 255, 255]    # background, sRGB 0..255
    missing_color_rgb: [200, 200, 200]  # surfels without colour, sRGB 0..255
    near_m: 0.01                # near plane, metres
    far_m: 20.0                 # far plane, metres

camera_front:                   # `--camera front`: on the cloud's +z side, +y up, looking at its bounding-box centre
  fov_y_deg: 30                 # vertical field of view, degrees
  margin_rel: 1.1               # the bounding box fills 1/margin_rel of the image height (or width)

view:                           # `facestream view`
  orbit_deg_per_px: 0.4         # rotation per pixel of drag, degrees
  zoom_per_step_rel: 0.1        # distance change per wheel step, fraction of the distance
  title_update_s: 0.5           # how often the fps in the title bar is refreshed, seconds

bench:                          # `facestream bench render` (Kim et al. 2012, Table 2)
  scan_config: scans/lee-perry-smith.yaml   # relative to configs/
  point_counts: [1004000, 471000, 186000, 33000]
  paper_fps: [28, 76, 120, 168] # Table 2, PC row, same order as point_counts
  width_px: 1280
  height_px: 720
  warmup_frames: 3
  frames: 15                    # timed frames per method and size; the median is reported
  profile_frames: 3             # extra frames with glFinish between passes for per-pass ms (not in fps); 0 = none
  seed: 1
