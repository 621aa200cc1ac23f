# Feature-adaptive spectral simplification (Kim et al., ETRI J. 2012, section
# III; Öztireli, Alexa & Gross 2010). Read by `facestream simplify`, the
# streaming stage and tests/resample. Every key is optional (defaults = the
# values below, which are also the C++ defaults); unknown keys are errors.
resample:
  spectral:
    sigma_p_mm: 1.0              # positional bandwidth when no target is given, millimetres (> 0)
    sigma_n: 0.5                 # normal bandwidth, unitless (|n_a - n_b|^2 = 2 - 2 cos angle); <= 0: off
    sigma_c_rgb: 0.15            # colour bandwidth, sRGB units on [0, 1] per channel; <= 0: off
    tau: 0.7                     # acceptance threshold on Delta = 1 - k^T K^-1 k, unitless in (0, 1)
    neighbourhood_radius: 2.5    # local system radius, kernel units (k < exp(-6.25) = 1.9e-3 beyond)
    max_neighbours: 64           # cap on samples per local system, count (0 = none)
    arithmetic: float            # float | double (double: exact to the brute-force reference)
    seed: 1                      # processing order
    target_tolerance_rel: 0.02   # sigma_p search stops within this fraction of the target count
    target_max_passes: 6         # most threshold passes the search may spend, count
    top_up_tau_step: 0.03        # top-up threshold decrement per pass, unitless
    oversample_rel: 0.0          # aim the search this fraction above the target, then trim, fraction
    pilot_min_points: 200000     # inputs this large first predict sigma_p from a pilot on a block subset, count (0 = never)
    pilot_block_stride: 4        # pilot: one spatial block in this many takes part, count (>= 2)
    selection: threshold         # threshold (single pass in random order, accept Delta > tau) | greedy (largest Delta first) | elimination (most crowded out first); issue 26, see README
    relaxation: none             # after the pass: none (the single pass) | delta (sweeps towards larger Delta, issue 26: more even, see README)
    relaxation_sweeps: 4         # sweeps over every sample, count (converges in ~4 on the head)
    relaxation_step_radius: 0.8  # farthest move of one sweep, kernel units (distance / (sigma_p w)); 0.4: evenness at 15 % -0.06
    relaxation_sharpness: 5.0    # repulsion exp(-s d^2), per kernel unit^2 (2 = first-order Delta, which is 0.02 less even)
    elimination_reach: 1.35      # elimination: reach of the crowding weight (1 - d/reach)^8, kernel units (<= neighbourhood_radius)
    elimination_limit_rel: 0.6   # elimination: pairs closer than this fraction of the reach weigh as if that far, fraction in [0, 1)
    elimination_stop_spacing: 0.975 # elimination without a target (incremental): stop when the most crowded sample weighs one neighbour this far, kernel units (< reach)
    elimination_pool_fraction: 1.0 # elimination: fraction of the input points that start as samples, fraction in (0, 1]
    positions: surface           # input (samples are input points) | surface (then moved over the surface to spread evenly, issue 26, see README: evenness 0.708 -> 0.857 at 15 %, position only 0.717 -> 0.889; the live stream picks its own, pipeline.resample.positions)
    surface_iterations: 32       # surface: repulsion steps of a full run, count (1,004k head, 15 % / 10 %, momentum 0.7: 0.857 / 0.854, position only 0.889 / 0.888; 64 plain steps: 0.855 / 0.852 in twice the time; see README, Evenness)
    surface_incremental_iterations: 8 # surface: repulsion steps of an incremental update, count (its new samples start among spread ones; 16: 7-11 ms more, the region's w = 1 samples 1.4 % farther apart)
    surface_step: 0.5            # surface: fraction of the weighted mean offset from the neighbours moved per step, in (0, 1]
    surface_momentum: 0.7        # surface: fraction of a sample's last move added to its next one (heavy ball), unitless in [0, 1); 0 = plain Jacobi steps (64 of them as even as 32 at 0.7)
    surface_reach: 2.0           # surface: neighbours farther than this push no more, kernel units (distance / (sigma_p w))
    surface_sharpness: 1.3       # surface: repulsion weight exp(-s d^2), per kernel unit^2 (1: 0.02 less even at 15 %, 1.6 or more: unstable)
    surface_fit_radius: 1.0      # surface: input points the local plane is fitted to, kernel units at the sample's scale
    surface_max_move: 0.3        # surface: longest move of one step, kernel units at the sample's scale
    surface_fit_sigma_n: 0.5     # surface: normal bandwidth of the plane fit, unitless (as sigma_n), in [0, 4]; 0 = plain plane fit
    surface_still_below_weight: 1.0 # surface: samples of feature weight below this stay at their input points (plane-fitted), unitless in [0, 1]; 0 = all move (features move: Fig. 4 features -3.8 dB at 15 %)
    surface_still_sweeps: 0      # surface: relaxation sweeps (relaxation_sharpness) moving the still samples among input points of their weight, count; 0 = off (issue 26, see README)
    surface_still_step_radius: 1.1 # surface: farthest move of one of those sweeps, kernel units (<= neighbourhood_radius - relaxation cutoff, 1.14 here; 0.8: half the gain)
  color_regression:              # eq. 5
    radius: 2.5                  # neighbourhood, kernel units of the position and normal terms
    tolerance_rgb: 1.0e-4        # stop when no channel moves more than this, sRGB units on [0, 1]
    max_iterations: 20           # cap on mean-shift steps per sample, count
  incremental:
    halo_cells: 1                # rings of grid cells re-sampled around changed cells, count
  baselines:
    seed: 1                      # random order / random choice of the baselines
    target_tolerance_rel: 0.005  # voxel / radius search tolerance before the random fix-up, fraction
    max_search_passes: 24        # cap on voxel / radius search passes, count
