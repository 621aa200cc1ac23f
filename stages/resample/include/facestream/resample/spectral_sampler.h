// SpectralSampler: feature-adaptive spectral simplification of a point-sampled
// surface (Kim et al., ETRI J. 2012, section III; after Öztireli, Alexa &
// Gross, "Spectral Sampling of Manifolds", ACM TOG 29(6) 2010, and Kim,
// Öztireli, Gross & Choi, "Adaptive surface splatting for facial rendering",
// CAVW 23(3-4) 2012). The derivation and every approximation are written at
// the top of src/spectral_sampler.cpp; /work/shared/design/spectral-sampling.md
// is the design note it follows.
//
// What it does: picks a subset of the input points (each keeps its position
// and normal; with `positions: surface` each is then moved over the surface
// to spread evenly) so that the Gaussian kernel
//     k(x, y) = exp(-|x - y|^2),  x = [p / (sigma_p w), n / sigma_n, c / sigma_c]
// is well represented by the samples. A candidate is accepted when its
// Schur complement  Delta = k(x,x) - k^T K^-1 k  against the samples near it
// exceeds tau. Density follows 1 / (sigma_p w)^2, so a feature weight w = 0.5
// (eyes, lips, brows) gets about four times the samples of skin (w = 1), and
// the normal and colour terms add samples across curvature and colour edges.
//
// Inputs:  a Surfels cloud (positions required; normals, colours, weights
//          optional: absent normals/colours drop that term, absent weights
//          mean w = 1); a target (count, ratio, or none = use sigma_p_mm).
// Outputs: SpectralSampling: the selected input indices and the scale used;
//          with `positions: surface` also each sample's new position and
//          normal on the surface (sampled_points() makes the point set).
// YAML:    the `resample.spectral` block of configs/resample.yaml.
// Threads: TBB inside; the result is bit-identical for a given seed whatever
//          the thread count (see "Parallelism" in the .cpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <glm/vec3.hpp>
#include <glm/gtc/type_precision.hpp>

#include "facestream/core/config.h"
#include "facestream/core/progress.h"
#include "facestream/geometry/surfels.h"

namespace facestream {

/// Floating-point type of the local Cholesky solves. float is the fast
/// default; double reproduces the brute-force reference to 1e-12 and is what
/// the exactness tests use.
enum class SpectralArithmetic { kFloat, kDouble };

/// What happens to the samples after the threshold pass (and the exact-count
/// top-up or trim). kNone is the scheme before issue 26 (one pass: random
/// sequential adsorption, in effect); kDelta runs relaxation sweeps that move
/// each sample to the nearby input point with the largest Delta against the
/// other samples, to first order (design note 4.7; "Relaxation" in
/// spectral_sampler.cpp).
enum class SpectralRelaxation { kNone, kDelta };

/// How the samples are chosen. kThreshold is the single pass in random order
/// (design note 4.3: accept when Delta > tau). kGreedy is greedy maximum-Delta
/// selection (design note 4.6: kernel farthest-point sampling, pivoted
/// incomplete Cholesky), always taking the point the samples represent worst,
/// with a lazy heap of upper bounds ("Greedy selection" in spectral_sampler.cpp).
/// kElimination is weighted sample elimination in the kernel space (Yuksel,
/// "Sample Elimination for Generating Poisson Disk Sample Sets", EG 2015):
/// every input point starts as a sample and the most crowded one is removed
/// until the count is reached ("Sample elimination" in spectral_sampler.cpp).
enum class SpectralSelection { kThreshold, kGreedy, kElimination };

/// Where the samples end up. kInput: at the selected input points (the
/// result is a subset of the input). kSurface: after the selection (and any
/// relaxation sweeps) each sample moves continuously over the surface, by a
/// repulsion among neighbouring samples in the kernel metric projected onto
/// the input's local plane fit (issue 26; "surface spreading" in
/// src/surface_spreading.cpp): the samples are then new points, with
/// positions and normals from the fit; colours come from eq. 5 at the new
/// positions (regress_colors over a point set). Needs normals: a cloud
/// without them keeps the input points. Samples of a feature weight below
/// surface_still_below_weight (the w = 0.5 features, by default) stay their
/// input points. kInput by default: on the 1,004k head kSurface lifts the
/// evenness at 15 % from 0.708 to 0.835 (0.851 with the features moving
/// too), but an incremental update takes twice the CPU time (README, "Evenness").
enum class SpectralPositions { kInput, kSurface };

/// The `resample.spectral` block. Every field is the YAML key of the same name.
struct SpectralSamplerConfig {
  /// Positional bandwidth sigma_p in millimetres, > 0. Used only when no
  /// target is given; with a target it is searched for (see target_*).
  float sigma_p_mm = 1.0f;
  /// Normal bandwidth, unitless (normals are unit vectors; |n_a - n_b|^2 =
  /// 2 - 2 cos angle). > 0; 0 or negative disables the normal term (sigma_n = inf).
  float sigma_n = 0.5f;
  /// Colour bandwidth in sRGB units on [0, 1] per channel. > 0; 0 or negative
  /// disables the colour term (sigma_c = inf).
  float sigma_c_rgb = 0.15f;
  /// Acceptance threshold on Delta, in (0, 1). Higher = sparser, more
  /// regular: the hard disk is sqrt(-ln(1 - tau) / 2) in kernel units. 0.7
  /// (design note: 0.5) keeps the closest pair above 0.7 of the mean spacing.
  float tau = 0.7f;
  /// Neighbourhood radius in kernel units (|x - y| in the scaled space): the
  /// samples farther away than this are ignored (k < exp(-r^2)). 2.5 (k <
  /// 1.9e-3, so an ignored sample lowers Delta by ~k^2 < 4e-6, the order of
  /// the float solve's own rounding) changes 0.5 % of the samples of the
  /// exact selection on the 1,004k head (3: 0.17 %) for a local system and
  /// grid cells 0.7 times the size; 5 makes the local solve exact to 1e-11.
  float neighbourhood_radius = 2.5f;
  /// Cap on the samples in one local system (nearest kept). 0 = no cap.
  std::uint32_t max_neighbours = 64;
  /// Local solves in float or double ("float" | "double").
  SpectralArithmetic arithmetic = SpectralArithmetic::kFloat;
  /// Seed of the random processing order.
  std::uint64_t seed = 1;
  /// Target search: stop the sigma_p search when the threshold pass is within
  /// this fraction of the target count, then top up / trim to the exact count.
  float target_tolerance_rel = 0.02f;
  /// Target search: most threshold passes (each a full pass over the input).
  std::uint32_t target_max_passes = 6;
  /// Top-up: threshold decrement per extra pass over the rejected points (> 0).
  /// Smaller keeps the added samples closer to the tau spacing but may need
  /// more passes over the rejected points: on the 1,004k head at 15 % (1.0 %
  /// short), 0.03 kept the closest pair of the trim (min spacing 0.188) in a
  /// third of a pass; 0.05 took a fifth of a pass but let the closest pair
  /// drop to 0.145.
  float top_up_tau_step = 0.03f;
  /// Oversampling before the trim, as a fraction of the target (>= 0): the
  /// sigma_p search aims at (1 + oversample_rel) * count and the lazy greedy
  /// trim removes the samples with the smallest leave-one-out Delta (the most
  /// redundant ones, which are the ones crowding a neighbour) down to the
  /// count. 0 = plain threshold pass plus top-up/trim of the remainder.
  float oversample_rel = 0.0f;
  /// Target search: inputs of at least this many points first run the pilot
  /// (threshold passes over one spatial block in pilot_block_stride, which
  /// predict the count of a full pass), so that the full pass usually lands
  /// within target_tolerance_rel at once. 0 = never (every search pass is a
  /// full pass); below ~200k points a full pass is cheap anyway.
  std::size_t pilot_min_points = 200000;
  /// Pilot: one block in this many takes part (>= 2); more = cheaper, noisier.
  std::uint32_t pilot_block_stride = 4;
  /// Relaxation after the pass ("none" | "delta"). Off by default: on the
  /// 1,004k head it makes the samples more even (0.737 -> 0.819 at 15 %) but
  /// costs the Fig. 4 feature regions ~1 dB and the incremental update three
  /// times its time (measured in issue 26's report).
  SpectralRelaxation relaxation = SpectralRelaxation::kNone;
  /// Selection scheme ("threshold" | "greedy"). With a target, greedy takes
  /// exactly the target count at the sigma_p the search found; without one
  /// (and in incremental updates) it stops where the largest Delta reaches tau.
  /// Threshold by default: on the 1,004k head at 15 % greedy is more even
  /// than the single pass (0.743 against 0.708) but less than the relaxation
  /// (0.787), takes 3.4 times the pass's time and 3.3 times the incremental
  /// update's CPU time, and costs the Fig. 4 feature regions 0.7 dB at 10 %
  /// (issue 26's report). Elimination with two relaxation sweeps is as even
  /// as the relaxation (0.786 against 0.787) at 2.7 times its time, and
  /// keeps ~3.1x the density where w = 0.5 (the pass: 3.5x).
  SpectralSelection selection = SpectralSelection::kThreshold;
  /// Relaxation sweeps (count); each visits every sample once. The sample
  /// count never changes.
  std::uint32_t relaxation_sweeps = 4;
  /// How far one sweep may move a sample, kernel units (positional distance
  /// over sigma_p w), > 0; with the repulsion's reach sqrt(ln(1e4) /
  /// relaxation_sharpness) at most neighbourhood_radius.
  float relaxation_step_radius = 0.8f;
  /// Sharpness s of the repulsion exp(-s d^2) that a sample minimises when
  /// it moves, per squared kernel unit, > 0: 2 is the first-order Delta
  /// (sum of k^2); sharper weighs the nearest neighbours more.
  float relaxation_sharpness = 5.0f;
  /// Elimination: reach d_max of the crowding weight (1 - d / d_max)^8, in
  /// kernel units (the pair's distance with the mean of the two positional
  /// scales), in (0, neighbourhood_radius]. It should be about the final
  /// spacing: 1.35 is the hexagonal spacing of the density the threshold
  /// pass reaches at tau = 0.7 (0.63 samples per kernel unit squared).
  float elimination_reach = 1.35f;
  /// Elimination: weight limiting (Yuksel's d_min): pairs closer than this
  /// fraction of the reach weigh as if this far apart, in [0, 1). 0 = off.
  float elimination_limit_rel = 0.6f;
  /// Elimination without a target (at_scale, incremental updates): stop when
  /// the most crowded sample weighs no more than one neighbour at this
  /// distance, kernel units, in (0, elimination_reach). With a target the
  /// count decides; 0.975 lies between where the 15 % run on the head (0.95)
  /// and the 10 % run on a flat patch (0.99) ended, so a fixed-scale run at
  /// the searched sigma_p keeps the target's count to within ~10 %.
  float elimination_stop_spacing = 0.975f;
  /// Elimination: the fraction of the input points that start as samples
  /// (chosen by a hash of the seed and the point index, so the same points
  /// in a full run and in any incremental region), in (0, 1]. Smaller is
  /// faster and less even.
  float elimination_pool_fraction = 1.0f;
  /// Where the samples end up ("input" | "surface"), see SpectralPositions.
  SpectralPositions positions = SpectralPositions::kSurface;
  /// positions: surface: Jacobi steps of the repulsion, count (0 = only the
  /// plane fit at the input points).
  std::uint32_t surface_iterations = 32;
  /// positions: surface: Jacobi steps of an incremental update's repulsion,
  /// count. Its new samples start among fixed neighbours that are already
  /// spread, so they need fewer steps than a full run (README, "Evenness").
  std::uint32_t surface_incremental_iterations = 8;
  /// positions: surface: fraction of the weighted mean offset from the
  /// neighbours that one step moves a sample, in (0, 1].
  float surface_step = 0.5f;
  /// positions: surface: fraction of a sample's last move added to its next
  /// one (heavy-ball momentum), unitless in [0, 1): the repulsion's slow
  /// modes, long waves of crowding across the face, then settle in fewer
  /// steps (README, "Evenness"). 0 = plain Jacobi steps.
  float surface_momentum = 0.7f;
  /// positions: surface: neighbours farther than this push no more, kernel
  /// units (distance / (sigma_p w), with the pair's mean w), in (0, 8].
  float surface_reach = 2.0f;
  /// positions: surface: sharpness s of the repulsion weight exp(-s d^2),
  /// per squared kernel unit, > 0: larger weighs the nearest neighbours more.
  float surface_sharpness = 1.3f;
  /// positions: surface: radius of the input points the plane is fitted to,
  /// kernel units at the sample's own scale, in (0, 8].
  float surface_fit_radius = 1.0f;
  /// positions: surface: longest move of one step, kernel units at the
  /// sample's own scale, in (0, 8] (keeps close pairs from overshooting).
  float surface_max_move = 0.3f;
  /// positions: surface: normal bandwidth of the plane fit, unitless (as
  /// sigma_n), in [0, 4]: input points whose normal differs from the
  /// sample's weigh exp(-|n_i - n|^2 / s^2) less, so a fit across a crease
  /// keeps to the sample's side. 0 = a plain plane fit.
  float surface_fit_sigma_n = 0.5f;
  /// positions: surface: samples of a feature weight below this stay where
  /// the selection put them (their input point, projected onto the plane
  /// fit), unitless in [0, 1]; 0 = every sample moves. They still push the
  /// samples that move. 1 (features stay): spreading inside the w = 0.5
  /// regions evens out the extra samples the selection's normal and colour
  /// terms place on brow hairs, lid creases and the lip line, which cost the
  /// Fig. 4 features 3.8 dB at 15 % (39.2 -> 35.3 dB; 4 steps instead of 16
  /// still 3.0 dB, moved samples snapped back to input points still 2.3 dB:
  /// it is where the samples sit, not how far they went), while skin moves
  /// cost them 0.3 dB (README, "Evenness").
  /// Applies only to a kernel with a normal or colour term (sigma_n or
  /// sigma_c_rgb > 0): without them the selection placed nothing to keep,
  /// and every sample spreads.
  float surface_still_below_weight = 1.0f;
  /// positions: surface: sweeps of the relaxation (relaxation_sharpness)
  /// that move the still samples (surface_still_below_weight) among the input
  /// points of their own weight, before the others spread; the other samples
  /// are fixed sites. Count, 0 = off. The still samples stay input points,
  /// with their own normals and colours.
  std::uint32_t surface_still_sweeps = 0;
  /// positions: surface: farthest move of one of those sweeps, kernel units
  /// (as relaxation_step_radius, and bounded alike).
  float surface_still_step_radius = 1.1f;

  /// Reads the keys of a `resample.spectral` mapping; errors name file:line: key.
  static SpectralSamplerConfig from_config(const ConfigNode& node);
};

/// How many samples to produce.
struct SampleTarget {
  std::size_t count = 0;  ///< exact sample count, 0 = not set
  double ratio = 0.0;     ///< fraction of the input in (0, 1], used when count == 0; 0 = not set
  /// The count this target means for `input_size` points; 0 if neither is set.
  std::size_t resolve(std::size_t input_size) const;
};

/// Time and work of one phase of a SpectralSampler call (diagnostics: they
/// say where the time goes and never influence the selection).
struct SpectralPhase {
  /// "validate", "area", "pilot", "grid", "pass", "greedy", "eliminate",
  /// "top-up", "trim", "relax", "relax still", "surface" or "output"
  std::string name;
  double seconds = 0.0;             ///< wall time
  double cpu_seconds = 0.0;         ///< CPU time of the whole process (all threads) during the phase
  float sigma_p_mm = 0.0f;          ///< bandwidth of a pass (0 for other phases)
  std::size_t samples = 0;          ///< samples at the end of the phase
  std::size_t evaluations = 0;      ///< Delta evaluations (one per candidate, plus re-solves)
  std::size_t hard_rejections = 0;  ///< evaluations settled by the hard-disk test before any solve
  std::size_t gathered = 0;         ///< neighbours collected by the other evaluations
  std::size_t solved_rows = 0;      ///< rows of the local Cholesky factors computed
  std::size_t resolves = 0;         ///< survivors re-solved after a batch conflict (most in parallel, see spectral_sampler.cpp)
};

/// Result of a spectral simplification.
struct SpectralSampling {
  /// Selected input indices, ascending. With positions: surface, the input
  /// point each sample started from (its labels and weight come from there).
  std::vector<std::uint32_t> indices;
  /// positions: surface only (else empty): each sample's position and unit
  /// normal on the surface, one per entry of `indices`, in the same order.
  std::vector<glm::vec3> positions;
  std::vector<glm::vec3> normals;
  float sigma_p_mm = 0.0f;             ///< positional bandwidth used
  std::uint32_t threshold_passes = 0;  ///< full threshold passes run (target search)
  std::size_t threshold_count = 0;     ///< samples after the last threshold pass
  std::size_t topped_up = 0;           ///< added by the exact-count top-up
  std::size_t trimmed = 0;             ///< removed by the exact-count trim
  double seconds = 0.0;                ///< wall time of the whole call
  std::vector<SpectralPhase> phases;   ///< where the time went, in order
};

/// Spectral simplification of a whole cloud. Stateless apart from its config;
/// calls are const and independent.
class SpectralSampler {
 public:
  /// Throws std::invalid_argument if a field of `config` is out of range (the
  /// message names the field and the value); from_config() reports the same
  /// checks as Error(kConfig) with file and line.
  explicit SpectralSampler(SpectralSamplerConfig config);

  /// Selects samples of `cloud`. With a target, searches sigma_p so that the
  /// threshold pass lands within target_tolerance_rel of the count (on inputs
  /// of pilot_min_points or more, first by pilot passes over a block subset,
  /// so one full pass usually suffices; every step aims half a tolerance
  /// below the count), then tops up (rejected points in processing order with
  /// a lowered threshold) or trims (smallest leave-one-out Delta first) to
  /// exactly the target. `phases` of the result says where the time went.
  /// Returns the selection; the cloud is not modified.
  /// Throws Error(kInput) naming the point for an empty cloud, a NaN/inf
  /// coordinate, a zero-length or NaN normal, a weight outside (0, 1], or a
  /// target above the input size.
  SpectralSampling operator()(const Surfels& cloud, const SampleTarget& target = {},
                              const ProgressFn& progress = {}) const;

  /// One threshold pass (or, with selection: greedy, greedy selection down
  /// to Delta = tau) at a fixed positional bandwidth (millimetres, > 0).
  /// Returns the selection (topped_up = trimmed = 0).
  SpectralSampling at_scale(const Surfels& cloud, float sigma_p_mm, const ProgressFn& progress = {}) const;

  /// The processing order of at_scale(): input indices, first processed first.
  /// It depends on the seed and the input size only (not on positions), which
  /// is what makes the selection invariant under rigid motions.
  std::vector<std::uint32_t> processing_order(std::size_t input_size) const;

  const SpectralSamplerConfig& config() const noexcept { return config_; }

 private:
  SpectralSamplerConfig config_;
};

/// The samples of `sampling` as points: `cloud.select(sampling.indices)`
/// with every attribute kept in step, and, where the sampling placed new
/// points (positions: surface), their positions and normals. Colours are
/// the start points' own: re-estimate them with regress_colors().
Surfels sampled_points(const Surfels& cloud, const SpectralSampling& sampling);

/// Statistics of one incremental update.
struct IncrementalUpdate {
  std::size_t changed_points = 0;  ///< points whose weight was set
  std::size_t region_cells = 0;    ///< grid cells re-sampled (dirty cells plus halo)
  std::size_t region_points = 0;   ///< input points in those cells
  std::size_t removed = 0;         ///< samples dropped in the region
  std::size_t added = 0;           ///< samples accepted in the region
  double seconds = 0.0;            ///< wall time
};

/// Incremental re-sampling for the streaming stage: keeps the sampling state of
/// one cloud at a fixed sigma_p and, when weights change, re-samples only the
/// grid cells that hold changed points plus `halo_cells` rings of cells around
/// them. Samples outside that region are left exactly as they were. Inside, the
/// same scheme as a full run (SpectralSampler::at_scale with the same config
/// and sigma_p): the threshold pass or greedy selection (`selection`, over the
/// region's points, with the outside samples as fixed neighbours), then the
/// relaxation sweeps over the region's samples, then (positions: surface) the
/// still samples' sweeps (surface_still_sweeps) over the region and the
/// surface spreading of the region's new samples against the kept ones, whose
/// surface points stay bit for bit, in surface_incremental_iterations steps
/// (a full run takes surface_iterations). Without relaxation the result equals a full re-run with
/// the new weights except where a change would have cascaded across the
/// region border; relaxed, it has as many samples, as evenly spread, but not
/// the same ones (tests/resample measure both).
class IncrementalSpectralSampler {
 public:
  /// Copies what it needs of `cloud` and runs a full threshold pass at
  /// `sigma_p_mm` (> 0). `halo_cells` >= 0: rings of grid cells (each
  /// neighbourhood_radius * sigma_p wide, see cell_size_m()) re-sampled
  /// around every cell that holds a changed point. An update costs time in
  /// proportion to the region (plus one merge over the sample list), not to
  /// the cloud.
  /// Throws as SpectralSampler::operator().
  IncrementalSpectralSampler(const Surfels& cloud, SpectralSamplerConfig config, float sigma_p_mm,
                             std::uint32_t halo_cells);
  ~IncrementalSpectralSampler();
  IncrementalSpectralSampler(IncrementalSpectralSampler&&) noexcept;
  IncrementalSpectralSampler& operator=(IncrementalSpectralSampler&&) noexcept;

  /// Current selection: input indices, ascending (a copy of a list kept up
  /// to date by every update; no scan of the cloud).
  std::vector<std::uint32_t> samples() const;
  /// With positions: surface, the current samples' positions and unit
  /// normals (one per entry of samples(), same order); empty otherwise.
  std::vector<glm::vec3> sample_positions() const;
  std::vector<glm::vec3> sample_normals() const;
  /// With positions: surface and a cloud with colours, the current samples'
  /// sRGB colours (same order as samples()): at a moved sample, the Gaussian
  /// mean of the input colours around its surface point (the fit that placed
  /// it, so it costs nothing); at a sample kept still, its input point's own.
  /// Empty otherwise. Cheaper than eq. 5 (regress_colors) over the whole set
  /// on every update, and closer to it than the start point's colour.
  std::vector<glm::u8vec3> sample_colors() const;
  /// Sets the weights of points `indices` (input indices) to `weights` (same
  /// length, each in (0, 1]) and re-samples the affected region.
  /// Throws Error(kInput) for an index out of range or a weight outside (0, 1].
  IncrementalUpdate update_weights(std::span<const std::uint32_t> indices, std::span<const float> weights);
  /// Edge length of the grid cells (metres) that halo_cells counts in.
  float cell_size_m() const;
  /// True for input points inside the region of the last update.
  std::vector<std::uint8_t> last_region_mask() const;

 private:
  /// positions: surface: spreads the region's new samples `fresh` (input
  /// indices, ascending) against the kept ones; `merged` is the new selection.
  void spread_region(std::span<const std::uint32_t> merged, std::span<const std::uint32_t> fresh);

  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace facestream
