# The hard-light benchmark's validation twin (issue 25): `facestream eval
# illumination --config configs/eval-illumination-validation.yaml`. The same
# grid, views and light as configs/eval-illumination.yaml, on two faces that
# neither the evaluation benchmark nor any model's training has (ICT
# identities 8, 9; IMM persons 1, 35): settings and training mixtures are
# chosen here, then measured once on the evaluation benchmark.
# The hard-light benchmark (issue 25): `facestream eval illumination
# --report F.json --plot F.png`. Still, neutral ICT FaceKit faces rendered by
# the virtual rig under one directional light at a time over a low ambient
# term, the light swept over the azimuth × elevation grid of a light stage or
# dome, seen by a frontal and two yawed cameras. Lighting is in linear light;
# the lamp casts shadows (nose, brows). Units are in the key names.
illumination:
  benchmark:
    seed: 125                  # surfel sampling and sensor noise: the same seed gives the same images
    # Light direction from the head towards the lamp: azimuth about the
    # vertical (0 = from the front, + = from the face's left, the frontal
    # camera's right), elevation above the horizontal; degrees. Each face and
    # view is also rendered under the frontal reference light (0, 0).
    azimuths_deg: [-130, -97.5, -65, -32.5, 0, 32.5, 65, 97.5, 130]
    elevations_deg: [-40, -7.5, 25, 57.5, 90]
    ambient: 0.05              # linear-light ambient term (the rig's default is 0.35)
    light_intensity: 1.1       # linear-light gain of the lamp on a surface facing it
    # Each face: an ICT identity shape coloured from an IMM photo. The IMM
    # persons of these photos (1, 35) are left out of the IMM-trained rows'
    # training, and identities 8, 9 and persons 1, 35 are held out of the
    # training renders' split.
    faces:
      - {ict_identity: 8, identity_weight: 1.0, imm_image: 01-1m}
      - {ict_identity: 9, identity_weight: 1.0, imm_image: 35-1f}
    views:
      count: 3                 # cameras on a ring around the head
      span_deg: 40             # first to last camera: -20, 0, +20 degrees of yaw
    camera:
      width_px: 640
      height_px: 480
      fov_y_deg: 36            # vertical field of view, degrees
      distance_m: 0.55         # from the head pivot, metres
      height_m: 0.03           # above the pivot, metres
    points: 150000             # surfels per face
    texture_px: 1024           # UV texture edge, pixels
    noise:                     # on 8-bit values: sigma^2 = read_sigma^2 + shot_gain * value
      read_sigma: 1.5
      shot_gain: 0.06
  eval:
    variants: [intensity, dog, canny, igo, dog_lcn]
    close_nme: 0.05            # a fit within this NME of the frontal-light fit holds (unitless)
    tracked_shift_px: 2.0      # simulated inter-frame motion for the tracked-frame fit cost, pixels
    heatmap_max_nme: 0.1       # top of the heat maps' colour scale (unitless)
    # Starts of every fit from its box, for this benchmark (0 = aam.fit.init_hypotheses,
    # else 1, 3 or 5). Every still is an acquisition; with one start, the frontal
    # reference fit of one face and view (identity 7, +20 deg) landed off for dog
    # and dog_lcn (NME 0.08-0.10), and all 45 of its grid fits then counted as moved
    # (seed 25, rig68: dog_lcn 80.7 % -> 94.3 % within 0.05 with 3 starts).
    init_hypotheses: 3
  # 68-point AAMs trained as the live tracker's is (README "Tracking a turning
  # head"), on the virtual rig's own renders, one per variant: rows
  # `<variant>_rig68`. The renders' split holds the benchmark's faces out
  # (identities 1, 4, 7; IMM persons 3, 14, 33), which `eval illumination`
  # checks on the config and on the renders' renders.csv.
  render_trained:
    # Key lights only (issue 25, README "Hard light"): with hard lamps in
    # training (aam-training-renders-hard-light.yaml, renders_dir
    # out/illumination/renders-hard-light) the intensity AAM itself holds
    # under hard light and the ratio stops measuring the preprocessing.
    renders_config: aam-training-renders-key-light.yaml    # relative to this file
    renders_dir: out/illumination/renders-key-light        # rendered there once (~15-25 min), then reused
    variants: [intensity, dog, canny, igo, dog_lcn]
    shape_retained_variance: 0.998   # fraction of the shape variance kept (pose dominates at +-45 deg of yaw), (0, 1]
