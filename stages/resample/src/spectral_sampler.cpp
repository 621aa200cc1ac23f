// Spectral simplification of point-sampled faces.
//
// Papers:
//  [O10] A. C. Öztireli, M. Alexa, M. Gross, "Spectral Sampling of Manifolds",
//        ACM TOG 29(6) (SIGGRAPH Asia) 2010.
//  [K12c] H. Kim, A. C. Öztireli, M. Gross, S.-M. Choi, "Adaptive surface
//        splatting for facial rendering", CAVW 23(3-4):363-373, 2012.
//  [K12e] Kim et al., "Feature Detection and Simplification of 3D Face Data
//        with Facial Expressions", ETRI J. 2012, section III (the seed).
//  Design note: /work/shared/design/spectral-sampling.md (a reconstruction:
//  the method sections of [O10] and [K12c] were not reachable; see the report
//  of issue 4 for which of its [I] items were checked and how).
//
// Derivation
// ----------
// Every input point i is embedded as x_i = [p_i / (sigma_p w_i), n_i / sigma_n,
// c_i / sigma_c] with the Gaussian kernel k(x, y) = exp(-|x - y|^2) [K12e]; the
// heat kernel's normalising constant is dropped so k(x, x) = 1. For a sample
// set S with Gram matrix K_S and a candidate x, with k = [k(x, s)]_{s in S},
//     Delta_S(x) = k(x, x) - k^T K_S^-1 k                              (1)
// is the Schur complement of K_S in K_{S+x}: det K_{S+x} = det K_S Delta_S(x),
// the GP posterior variance at x, and the squared RKHS distance of k(x, .) to
// span{k(s, .)}. Summed over the input it is trace(K - K_nystrom), the kernel
// spectrum the samples fail to carry, which is how [O10] phrases a sample's
// "effect on the spectrum". Delta lies in [0, 1], is 0 at samples, and never
// grows when S grows (design note 3a-3e, checked numerically there and in
// tests/resample/spectral_sampler_test.cpp against a brute-force reference).
//
// Selection (design note 4.2-4.4): visit the points in a random order fixed by
// the seed and accept x when Delta_S(x) > tau, S being the samples accepted so
// far. One pass, nothing removed. Because Delta_S(x) <= 1 - k(x, s)^2 for every
// s, accepted points are at least sqrt(-ln(1 - tau) / 2) apart in the scaled
// space (a hard Poisson-disk radius), and when the pass ends every rejected
// point has Delta <= tau (maximal coverage, no holes). Density follows
// rho(tau) / (sigma_p w)^2 per unit area in flat, single-coloured regions, so
// w = 0.5 gives four times the density of w = 1; the normal and colour terms
// shorten the kernel across curvature and colour edges and so add samples there.
//
// Approximations, each with its bound:
//  A1 Locality. Only samples within `neighbourhood_radius` r of x in the
//     scaled space enter (1): beyond it k < exp(-r^2), and a sample at kernel
//     value k lowers Delta by about k^2 at most (r = 3: 1.2e-4 and 1.5e-8;
//     the default r = 2.5: 1.9e-3 and 3.7e-6, the order of A4's rounding).
//     The local system therefore has m ~ rho(tau) pi r^2 samples (~24 for
//     tau = 0.5, r = 3), solved by Cholesky: cost O(m^3) per accepted point,
//     linear in the input. `max_neighbours` caps m (nearest kept) for
//     degenerate input. Measured on the 1,004k head at the 15 % bandwidth
//     against r = 5 in double (exact to 1e-11): r = 3 changes 0.17 % of the
//     samples, r = 2.5 0.51 %, r = 2 2.6 % (float and double alike), while
//     r = 2.5 made the incremental update of the benchmark a fifth to a
//     third faster than r = 3 (medians 27.6 against 34.9 ms and 23.5
//     against 34.6 ms in two interleaved sittings).
//  A2 Per-query scale (design note 2.4). Taken literally, p / (sigma_p w) with
//     a different w per point is not translation invariant (shifting the cloud
//     changes |p_a / w_a - p_b / w_b|). We take differences first and scale by
//     the query's weight: every entry of the query's local system, k(x, s) and
//     k(s, t), uses |p_s - p_t|^2 / (sigma_p w_q)^2. Each local Gram matrix is
//     then a valid Gaussian one, and the selection is invariant under rigid
//     motions of positions and normals (tested). A sample's own weight only
//     matters for its own acceptance.
//  A3 Early exit. The neighbours enter the incremental Cholesky nearest first;
//     as Delta only decreases, the solve stops as soon as it reaches tau: the
//     rejection is exact, it is just found earlier (most rejections take 1-3
//     samples).
//  A3b Hard rejection. Delta_S(x) <= 1 - k(x, s)^2 for any single sample s,
//     so the gather stops at the first visible sample closer than
//     sqrt(-ln(1 - tau) / 2) (own grid cell first) and rejects without any
//     solve; the solve would have rejected at its first neighbour. Most
//     rejections end here, after a few distance tests.
//  A4 Arithmetic. float by default (relative error ~1e-6 in Delta, so a
//     candidate within ~1e-5 of tau may flip); double reproduces the global
//     brute-force reference exactly except ties |Delta - tau| < 1e-9.
//  A5 Exact count (design note 4.5). sigma_p is searched (secant on log count
//     against log sigma_p, bracketed, falling back to bisection) until a pass
//     lands within target_tolerance_rel of the count; the rest is closed by a
//     top-up (rejected points in processing order, accepted when Delta against
//     all current samples exceeds tau - k * top_up_tau_step) or a trim (lazy
//     greedy removal of the smallest leave-one-out Delta = 1 / [K^-1]_ii,
//     design note 3d). Both touch only that few percent of the samples.
//     Pilot: on large inputs (pilot_min_points) the first search steps are
//     threshold passes over one spatial block in pilot_block_stride (blocks
//     6 neighbourhood radii wide); the samples at least one radius inside
//     their block see their whole neighbourhood, so interior samples / interior
//     points times the input size predicts the full pass's count (within ~1 %
//     on the 1,004k head, measured) for a fraction of a pass. The full pass at
//     the predicted sigma_p then usually lands inside the tolerance at once.
//     The pilot only chooses sigma_p: the selection criterion is unchanged.
//
// Relaxation (issue 26; design note 4.6-4.7)
// ------------------------------------------
// The pass in random order is random sequential adsorption in effect: on the
// 1,004k head its samples were no more even than a voxel grid's. With
// `relaxation: delta` (off by default, see spectral_sampler.h), after the
// pass (and the exact-count top-up or trim) `relaxation_sweeps` sweeps move
// every sample, one at a time, to the input point within
// `relaxation_step_radius` (kernel units at the sample's own scale) that
// minimises its repulsion energy E(x) = sum_t exp(-s |x - t|^2) against the
// other samples t, in the full kernel space (normal and colour terms
// included, so samples across a colour edge do not push each other and the
// edges keep their samples). For well-separated samples
// Delta(x) ~ 1 - sum_t k(x, t)^2, so at s = 2 this is the move to the largest
// Delta of design note 4.7, to first order; s = `relaxation_sharpness` = 5
// weighs the nearest neighbours more and measured more even (plane, 10 %:
// 0.814 at s = 2, 0.834 at s = 5, the same at 8; s = 1 or less clusters).
// The moving sample keeps its scale (weight) while it moves, and the count
// never changes. Each sweep is Gauss-Seidel: the cells are split into 27
// classes by their coordinates modulo 3; a cell's relaxation reads and writes
// only cells within one of it, two cells of a class are three apart, so a
// class runs in parallel with the result of any order, and within a cell the
// samples go in rank order and ties are settled by rank: the same samples for
// any thread count. A cell none of whose neighbours changed since it was
// last relaxed is skipped (it would decide the same). Measured and rejected:
//  - discrete Lloyd (each sample to the input point nearest the centroid of
//    the input points closest to it): stalls after one sweep, as the centroid
//    moves less than the input spacing (plane at 15 %: 0.736 -> 0.723) and
//    pairs collapse (min spacing 0.75 -> 0.12);
//  - moves within the own cell only (8 parity classes): 0.01 less even, the
//    samples could not cross cell borders.
// The samples stay input points (indices), so evenness is bounded by the
// input spacing: a hexagonal packing snapped to points 6.7 times as dense
// (15 %) loses about a tenth of its nearest-neighbour distance.
//
// Surface positions (issue 26)
// ----------------------------
// With `positions: surface`, after the selection, the top-up or trim and
// the relaxation sweeps, the samples leave the input points: a repulsion
// among neighbouring samples in the kernel metric, each step projected onto
// the plane fit of the nearby input points (surface_spreading.cpp). The
// selection (indices) is unchanged and stays the result's `indices`; the
// new positions and normals come beside it. An incremental update spreads
// the region's new samples with the kept samples as fixed neighbours, in
// surface_incremental_iterations steps (fewer than a full run's: they start
// among neighbours that are spread already). With surface_still_sweeps the
// still (feature) samples first take relaxation sweeps among the input
// points of their own weight, the others fixed (in a full run and in an
// update's region alike).
//
// Greedy selection (issue 26; design note 4.6)
// --------------------------------------------
// `selection: greedy` replaces the pass in random order by greedy maximum-
// Delta selection: always accept the point with the largest Delta against the
// samples so far (kernel farthest-point sampling; pivoted incomplete Cholesky
// of the kernel matrix; greedy log-det, since det K grows by Delta). Each new
// sample lands in the largest hole the kernel sees, instead of wherever the
// random order happens to be, so the hard disk of the pass still holds and
// the spacing is more regular. Lazy evaluation keeps it near-linear: a
// max-heap holds an upper bound on every candidate's Delta (1 at the start;
// Delta only falls as samples are added). The popped maximum is re-solved
// exactly against the current samples; if it still leads it is the true
// maximum and is accepted, else it goes back with its exact value. A key
// stays exact while no sample lands in the grid cells its solve reads (a
// stamp per cell), and a leading exact key is accepted without a solve.
// Measured on the 1,004k head at 15 %: 2.5 solves per input point. Solving
// only until Delta fell below the next key (the pass's early exit) took 4.0
// evaluations per point and twice the CPU time: the looser bounds brought
// the same candidates back to the top again and again. Ties go to the lower rank of the seeded order, so the result depends
// on the seed only; the loop is sequential, so it is the same for any thread
// count. With a target, greedy takes exactly the count at the sigma_p the
// search found (on large inputs the pilot's prediction: no full threshold
// pass runs), so no top-up or trim; at a fixed scale and in incremental
// updates it stops where the largest remaining Delta reaches tau (the
// pass's maximal coverage). An incremental update runs it over the region's
// points with the samples outside as fixed neighbours.
//
// Sample elimination (issue 26)
// -----------------------------
// `selection: elimination` is weighted sample elimination (C. Yuksel, "Sample
// Elimination for Generating Poisson Disk Sample Sets", Eurographics 2015)
// with the paper's kernel distance: every input point starts as a sample with
// the crowding weight W_i = sum_j (1 - max(d_ij, d_min) / d_max)^8 over the
// others within d_max = `elimination_reach`; the most crowded one (ties: the
// higher rank) is removed and its neighbours' weights lowered, until the count
// is reached. d_ij is the kernel distance with the larger of the pair's two
// positional factors 1 / (sigma_p w)^2 (symmetric, so a removal subtracts what
// it added; the feature side's scale, as a feature query sees the pair in A2);
// the normal and colour terms enter as in the pass, so w = 0.5 regions and
// colour edges keep their extra samples. d_min = `elimination_limit_rel` d_max
// is Yuksel's weight limiting (pairs closer than d_min all weigh alike), which
// keeps the elimination from only pulling apart the closest pairs: on a flat
// patch at 10 % it lifts the evenness from 0.756 to 0.806 (a reference
// implementation in 2-D gave 0.764 and 0.826). d_max = 1.35 is the hexagonal
// spacing of the pass's density at tau = 0.7 (rho = 0.63), so sigma_p keeps
// its meaning: with a target the pilot's sigma_p is used (as for greedy) and
// the elimination stops at the count; at a fixed scale and in incremental
// updates it stops when the most crowded sample weighs no more than one
// neighbour at `elimination_stop_spacing`. Measured and rejected: d_max 1.6
// or 2 (d_min then reaches the final spacing, the weights tie and it clusters:
// 0.767, 0.336), d_min = 0.5 d_max (0.764); a pool of half the points is
// faster but starves the w = 0.5 regions (head density ratio 2.41). The
// weights come from a parallel pass over the pool in grid-cell order, each
// sum in rank order; the removals are sequential (an indexed 4-ary heap whose
// order is total), so the result is the same for any thread count and pool
// order. An incremental update runs it over the region's points with the
// samples outside as fixed neighbours that add weight but are never removed.
//
// Parallelism and determinism
// ---------------------------
// The pass is defined sequentially, in processing order. It runs in batches of
// consecutive candidates: phase A solves every candidate of the batch in
// parallel against the samples accepted before the batch; a rejection there is
// final (later samples only lower Delta). Phase B settles the survivors: one
// with no earlier survivor of the same batch inside its kernel ball (the
// neighbourhood its solve gathers; tested exactly, with a 1e-5 relative
// margin against rounding) saw exactly the sample set the sequential pass
// shows it and is accepted. The others are re-solved, in parallel, against
// all earlier survivors (each query sees only earlier ranks), which is exact
// unless one of those survivors is itself rejected; walking them in order,
// the few with a rejected survivor inside their ball are re-solved once more
// against the then sequential state. (Passes that see every sample, or stop
// at a count, walk the survivors in order and re-solve the touched ones
// serially.) The output is therefore the sequential one (up to the float
// ties of A4, where the batch and the sequential solve may stop after
// different numbers of neighbours), for any thread count and any batch size;
// batch sizes adapt to the measured conflict rate from counts only, so even
// the schedule is reproducible. Neighbours are sorted by (distance, rank)
// before the solve, so no result depends on the grid layout, on the order of
// a cell's sample slots or on which thread ran what. The processing order
// depends on the seed and the input size alone (a Mersenne-Twister shuffle of
// the indices).
//
// Incremental re-sampling: the samples of the grid cells that hold changed
// points and of `halo_cells` rings around them are dropped and the cells'
// points re-run in processing order, each seeing only samples of earlier rank
// (inside the region: the ones re-accepted so far; outside: the kept ones).
// This is the full pass restricted to the region with the outside frozen, so it
// equals a full re-run wherever the full re-run would not have changed a
// sample outside the region; changes cascade through the random order but
// decay within a couple of kernel radii (measured in the tests). Then the
// region's samples are relaxed like a full run's, moving only to points of
// the region, with the samples outside as fixed neighbours, so the outside
// stays bit for bit. The region's relaxed samples are not the full run's
// (a relaxation from another start settles in another local optimum), but
// as many and as even (tested).
#include "facestream/resample/spectral_sampler.h"

#include <algorithm>
#include <bit>
#include <time.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <unordered_map>

#include <glm/common.hpp>
#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "facestream/core/error.h"
#include "radix_sort.h"
#include "spectral_engine.h"
#include "surface_spreading.h"

namespace facestream {

using resample_detail::SpectralEngine;
using resample_detail::Visibility;

namespace {

constexpr std::size_t kNoLimit = std::numeric_limits<std::size_t>::max();

/// Checks what the sampler needs of a cloud; throws Error(kInput) naming the
/// first offending point.
void validate_cloud(const Surfels& cloud, std::string_view who) {
  try {
    cloud.validate();
  } catch (const std::invalid_argument& e) {
    fail(ErrorCode::kInput, "{}: inconsistent point cloud: {}", who, e.what());
  }
  if (cloud.empty()) fail(ErrorCode::kInput, "{}: the point cloud is empty", who);
  if (cloud.size() > std::numeric_limits<std::uint32_t>::max() / 2)
    fail(ErrorCode::kInput, "{}: {} points is more than this sampler indexes", who, cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const glm::vec3& p = cloud.positions[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      fail(ErrorCode::kInput, "{}: point {} has a non-finite coordinate ({}, {}, {})", who, i, p.x, p.y, p.z);
  }
  if (cloud.has_normals()) {
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      const glm::vec3& n = cloud.normals[i];
      const float len = glm::length(n);
      if (!std::isfinite(len) || len < 1e-3f)
        fail(ErrorCode::kInput, "{}: point {} has a zero-length or non-finite normal ({}, {}, {})", who, i, n.x, n.y,
             n.z);
    }
  }
  if (cloud.has_weights()) {
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      const float w = cloud.weights[i];
      if (!(w > 0.0f && w <= 1.0f)) fail(ErrorCode::kInput, "{}: point {} has weight {} outside (0, 1]", who, i, w);
    }
  }
}

/// Unit normals: the kernel assumes |n| = 1 (scans may store slightly
/// unnormalised normals). Returns the cloud unchanged when already unit.
const Surfels& with_unit_normals(const Surfels& cloud, Surfels& storage) {
  if (!cloud.has_normals()) return cloud;
  bool unit = true;
  for (const glm::vec3& n : cloud.normals)
    if (std::abs(glm::dot(n, n) - 1.0f) > 1e-4f) {
      unit = false;
      break;
    }
  if (unit) return cloud;
  storage = cloud;
  for (glm::vec3& n : storage.normals) n = glm::normalize(n);
  return storage;
}

/// Flat-region sample density rho(tau) in samples per sigma_p^2 (design note
/// 2.3, a measured table), linearly interpolated; only seeds the search.
double density_per_sigma2(double tau) {
  constexpr double kTau[] = {0.3, 0.5, 0.7, 0.9};
  constexpr double kRho[] = {1.12, 0.84, 0.63, 0.41};
  std::size_t k = 0;
  while (k + 2 < std::size(kTau) && tau > kTau[k + 1]) ++k;
  const double t = (tau - kTau[k]) / (kTau[k + 1] - kTau[k]);
  return std::max(0.05, kRho[k] + t * (kRho[k + 1] - kRho[k]));
}

/// Effective area sum over the surface of 1 / w^2 (m^2), from voxel occupancy
/// at a voxel size holding ~8 points each. A cube cut by a randomly oriented
/// plane of area A is hit 1.5 A / s^2 times on average (Cauchy: mean
/// projected area of a cube = 1.5 s^2), hence A ~ occupied * s^2 / 1.5.
/// Only the first kAreaSubsample points of the processing `order` (a uniform
/// random subsample, as the order is a seeded shuffle) are binned: the
/// estimate only seeds the sigma_p search, and binning all of a 1M-point
/// cloud twice took 0.11 s of one core, a tenth of the whole simplification.
constexpr std::size_t kAreaSubsample = 131072;

double effective_area_m2(const Surfels& cloud, std::span<const std::uint32_t> order) {
  const std::span<const std::uint32_t> subset = order.first(std::min(order.size(), kAreaSubsample));
  const Bounds b = bounds_of(cloud.positions);
  const double diag = std::max<double>(b.diagonal(), 1e-9);
  double s = diag * std::sqrt(5.3 / static_cast<double>(subset.size()));
  double area = 0.0;
  for (int round = 0; round < 2; ++round) {
    resample_detail::FlatCellMap ids;
    ids.reset(subset.size() / 8 + 16);
    std::vector<std::pair<std::uint32_t, double>> voxels;  // count, sum 1/w^2
    for (const std::uint32_t i : subset) {
      const glm::vec3 p = cloud.positions[i] - b.min;
      const auto key = resample_detail::pack_cell(static_cast<std::int64_t>(p.x / s), static_cast<std::int64_t>(p.y / s),
                                                  static_cast<std::int64_t>(p.z / s));
      std::uint32_t id = ids.find(key);
      if (id == resample_detail::FlatCellMap::kMissing) {
        id = static_cast<std::uint32_t>(voxels.size());
        ids.insert(key, id);
        voxels.emplace_back(0u, 0.0);
      }
      const double w = weight_at(cloud, i);
      voxels[id].first += 1;
      voxels[id].second += 1.0 / (w * w);
    }
    area = 0.0;
    for (const auto& v : voxels) area += s * s / 1.5 * v.second / v.first;
    const double per_voxel = static_cast<double>(subset.size()) / static_cast<double>(voxels.size());
    s *= std::sqrt(8.0 / std::max(per_voxel, 0.5));
    s = std::max(s, diag / static_cast<double>(1 << 19));
  }
  return area;
}

std::span<const std::uint32_t> all_candidates(const SpectralEngine& engine) { return engine.local_order(); }

// Pilot of the sigma_p search (A5). One block in pilot_block_stride of a grid
// of cubic blocks kPilotBlockRadii neighbourhood radii wide takes part;
// samples at least one neighbourhood radius inside their block have their
// whole neighbourhood in the pilot, so their density is that of the full pass
// (up to the weak cascade from the block border), and count / points there
// times the input size predicts the full count for a fraction of a pass.
// Blocks of 6 radii leave (4/6)^2 = 44 % of a block's surface inside the margin.
constexpr double kPilotBlockRadii = 6.0;
// Pilot passes before the first full pass: the second corrects the slope
// assumption of the first (count ~ sigma^-2), and is skipped when the first
// already predicts a count within half the tolerance.
constexpr std::uint32_t kPilotRounds = 2;

struct PilotSubset {
  Surfels cloud;                       ///< the points of the chosen blocks
  std::vector<std::uint32_t> order;    ///< processing order restricted to them (pilot indices)
  std::vector<std::uint8_t> interior;  ///< per pilot point: inside its block by the margin
  double block_m = 0.0;
  glm::dvec3 origin{0.0};  ///< block grid corner
};

/// The pilot's points for blocks of edge `block_m` (metres); deterministic
/// (block choice by a hash of the block coordinates, order = the global one).
PilotSubset pilot_subset(const Surfels& cloud, std::span<const std::uint32_t> order, double block_m,
                         std::uint32_t stride) {
  PilotSubset pilot;
  pilot.block_m = block_m;
  // Half a block below the bounding box, so that a surface lying along the
  // box (a plane, the extremes of a scan) runs through block middles, not
  // along block faces where no point would count as interior.
  pilot.origin = glm::dvec3(bounds_of(cloud.positions).min) - 0.5 * block_m;
  const double inv = 1.0 / block_m;
  // Block membership in parallel (a hash per point), compaction in order.
  std::vector<std::uint8_t> keep(cloud.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cloud.size(), 16384), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const glm::dvec3 b = glm::floor((glm::dvec3(cloud.positions[i]) - pilot.origin) * inv);
      std::uint64_t h = resample_detail::pack_cell(static_cast<std::int64_t>(b.x), static_cast<std::int64_t>(b.y),
                                                   static_cast<std::int64_t>(b.z));
      // splitmix64 finaliser: neighbouring blocks get unrelated hashes.
      h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ull;
      h = (h ^ (h >> 27)) * 0x94d049bb133111ebull;
      h ^= h >> 31;
      keep[i] = h % stride == 0;
    }
  });
  std::vector<std::uint32_t> chosen;
  std::vector<std::int32_t> pilot_index(cloud.size(), -1);
  for (std::uint32_t i = 0; i < cloud.size(); ++i) {
    if (!keep[i]) continue;
    pilot_index[i] = static_cast<std::int32_t>(chosen.size());
    chosen.push_back(i);
  }
  pilot.cloud = cloud.select(chosen);
  pilot.order.reserve(chosen.size());
  for (const std::uint32_t i : order)
    if (pilot_index[i] >= 0) pilot.order.push_back(static_cast<std::uint32_t>(pilot_index[i]));
  return pilot;
}

/// Marks the pilot points at least `margin_m` inside their block.
void mark_interior(PilotSubset& pilot, double margin_m) {
  pilot.interior.assign(pilot.cloud.size(), 0);
  const double inv = 1.0 / pilot.block_m;
  const double lo = margin_m * inv, hi = 1.0 - margin_m * inv;
  for (std::size_t i = 0; i < pilot.cloud.size(); ++i) {
    const glm::dvec3 u = (glm::dvec3(pilot.cloud.positions[i]) - pilot.origin) * inv;
    const glm::dvec3 f = u - glm::floor(u);
    pilot.interior[i] = f.x >= lo && f.x <= hi && f.y >= lo && f.y <= hi && f.z >= lo && f.z <= hi;
  }
}

double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

/// Records SpectralPhase entries: wall and process CPU time since the last
/// mark, and the engine's work counters over the same span.
class PhaseRecorder {
 public:
  explicit PhaseRecorder(std::vector<SpectralPhase>& out) : out_(out) { mark(nullptr); }
  /// Starts the next phase now (engine counters are taken from `engine`, may be null).
  void mark(const SpectralEngine* engine) {
    wall_ = std::chrono::steady_clock::now();
    cpu_ = process_cpu_seconds();
    base_ = engine ? engine->counters() : resample_detail::EngineCounters{};
  }
  /// Ends the current phase as `name` and starts the next one.
  void record(std::string name, const SpectralEngine* engine, float sigma_p_mm = 0.0f) {
    SpectralPhase p;
    p.name = std::move(name);
    p.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_).count();
    p.cpu_seconds = process_cpu_seconds() - cpu_;
    p.sigma_p_mm = sigma_p_mm;
    if (engine) {
      const resample_detail::EngineCounters& c = engine->counters();
      p.samples = engine->sample_count();
      p.evaluations = c.evaluations - base_.evaluations;
      p.hard_rejections = c.hard_rejections - base_.hard_rejections;
      p.gathered = c.gathered - base_.gathered;
      p.solved_rows = c.solved_rows - base_.solved_rows;
      p.resolves = c.resolves - base_.resolves;
    }
    out_.push_back(std::move(p));
    mark(engine);
  }

 private:
  std::vector<SpectralPhase>& out_;
  std::chrono::steady_clock::time_point wall_;
  double cpu_ = 0.0;
  resample_detail::EngineCounters base_;
};

/// Calls f(key, field, range) for every ranged setting of `c`, in an order
/// where a range that depends on other settings (relaxation_step_radius)
/// comes after them: the one list both from_config (file values) and
/// check_config (values a caller set) check against.
template <class Config, class F>
void for_each_ranged_setting(Config& c, F&& f) {
  f("sigma_p_mm", c.sigma_p_mm, ValueRange::above(0));
  f("tau", c.tau, ValueRange::open(0, 1));
  f("neighbourhood_radius", c.neighbourhood_radius, ValueRange::closed(1, 8));
  f("target_tolerance_rel", c.target_tolerance_rel, ValueRange::open(0, 0.5));
  f("target_max_passes", c.target_max_passes, ValueRange::at_least(1));
  f("top_up_tau_step", c.top_up_tau_step, ValueRange::open(0, 1));
  f("oversample_rel", c.oversample_rel, ValueRange::closed(0, 4));
  f("pilot_block_stride", c.pilot_block_stride, ValueRange::at_least(2));
  f("relaxation_sweeps", c.relaxation_sweeps, ValueRange::at_most(1000));
  f("relaxation_sharpness", c.relaxation_sharpness, ValueRange::open_closed(0, 100));
  // The elimination's pairs must lie inside the neighbourhood the grid covers.
  f("elimination_reach", c.elimination_reach, ValueRange::open_closed(0, c.neighbourhood_radius));
  f("elimination_limit_rel", c.elimination_limit_rel, ValueRange{0.0, 1.0, false, true});
  f("elimination_stop_spacing", c.elimination_stop_spacing, ValueRange::open(0, c.elimination_reach));
  f("elimination_pool_fraction", c.elimination_pool_fraction, ValueRange::open_closed(0, 1));
  f("surface_iterations", c.surface_iterations, ValueRange::at_most(1000));
  f("surface_incremental_iterations", c.surface_incremental_iterations, ValueRange::at_most(1000));
  f("surface_step", c.surface_step, ValueRange::open_closed(0, 1));
  f("surface_momentum", c.surface_momentum, ValueRange{0.0, 1.0, false, true});
  f("surface_reach", c.surface_reach, ValueRange::open_closed(0, 8));
  f("surface_sharpness", c.surface_sharpness, ValueRange::open_closed(0, 100));
  f("surface_fit_radius", c.surface_fit_radius, ValueRange::open_closed(0, 8));
  f("surface_max_move", c.surface_max_move, ValueRange::open_closed(0, 8));
  f("surface_fit_sigma_n", c.surface_fit_sigma_n, ValueRange::closed(0, 4));
  f("surface_still_below_weight", c.surface_still_below_weight, ValueRange::closed(0, 1));
  f("surface_still_sweeps", c.surface_still_sweeps, ValueRange::at_most(1000));
  // The step plus the kernel's reach must stay inside the neighbourhood the
  // relaxation gathers: at most neighbourhood_radius − sqrt(ln(1e4) / sharpness).
  f("relaxation_step_radius", c.relaxation_step_radius,
    ValueRange::open_closed(0, c.neighbourhood_radius - resample_detail::relaxation_cutoff(c)));
  f("surface_still_step_radius", c.surface_still_step_radius,
    ValueRange::open_closed(0, c.neighbourhood_radius - resample_detail::relaxation_cutoff(c)));
}

void check_config(const SpectralSamplerConfig& c) {
  for_each_ranged_setting(c, [](const char* key, auto value, const ValueRange& range) {
    check_in_range(fmt::format("SpectralSamplerConfig.{}", key), static_cast<double>(value), range);
  });
}

/// Sweeps of the configured relaxation (0 for "none").
std::uint32_t relaxation_sweeps(const SpectralSamplerConfig& c) {
  return c.relaxation == SpectralRelaxation::kDelta ? c.relaxation_sweeps : 0;
}

/// Selects among `candidates` at the engine's scale until the largest (greedy)
/// or the processing-order (threshold) Delta is at or below tau; returns the
/// samples added. Threshold candidates must be in processing order.
std::size_t select_at_tau(SpectralEngine& engine, const SpectralSamplerConfig& c,
                          std::span<const std::uint32_t> candidates, const ProgressFn& progress) {
  if (c.selection == SpectralSelection::kGreedy) return engine.greedy_select(candidates, kNoLimit, c.tau);
  if (c.selection == SpectralSelection::kElimination)
    return engine.eliminate(candidates, 0, c.elimination_stop_spacing, c.elimination_pool_fraction);
  return engine.threshold_pass(candidates, c.tau, Visibility::kEarlierRank, kNoLimit, progress, "spectral sampling",
                               0.0, 1.0);
}

/// True where positions: surface applies to `cloud` (it needs normals).
bool spreads(const SpectralSamplerConfig& c, const Surfels& cloud) {
  return c.positions == SpectralPositions::kSurface && cloud.has_normals();
}

/// positions: surface: the weight below which samples stay still. They keep
/// what the kernel's normal and colour terms placed (surface_still_below_weight's
/// note); a kernel without those terms placed nothing to keep, so there every
/// sample spreads (0).
float still_below_weight(const SpectralSamplerConfig& c) {
  return c.sigma_n > 0.0f || c.sigma_c_rgb > 0.0f ? c.surface_still_below_weight : 0.0f;
}

/// positions: surface: relaxes the samples kept still (still_below_weight)
/// among the input points of `region_cells` (empty = all), the other
/// samples fixed; nothing unless spreading applies.
void relax_still_samples(SpectralEngine& engine, const SpectralSamplerConfig& c, bool spreading,
                         std::span<const std::uint32_t> region_cells) {
  const float still_below = still_below_weight(c);
  if (!spreading || c.surface_still_sweeps == 0 || !(still_below > 0.0f)) return;
  engine.relax(region_cells, c.surface_still_sweeps, c.surface_still_step_radius, still_below);
}

/// The spreading settings of `c` at sigma_p (metres).
resample_detail::SpreadSettings spread_settings(const SpectralSamplerConfig& c, float sigma_p_m) {
  resample_detail::SpreadSettings s;
  s.sigma_p_m = sigma_p_m;
  s.inv_sigma_n2 = c.sigma_n > 0.0f ? 1.0f / (c.sigma_n * c.sigma_n) : 0.0f;
  s.inv_sigma_c2 = c.sigma_c_rgb > 0.0f ? 1.0f / (c.sigma_c_rgb * c.sigma_c_rgb) : 0.0f;
  s.iterations = c.surface_iterations;
  s.reach = c.surface_reach;
  s.sharpness = c.surface_sharpness;
  s.step = c.surface_step;
  s.momentum = c.surface_momentum;
  s.fit_radius = c.surface_fit_radius;
  s.max_move = c.surface_max_move;
  s.fit_inv_sigma_n2 = c.surface_fit_sigma_n > 0.0f ? 1.0f / (c.surface_fit_sigma_n * c.surface_fit_sigma_n) : 0.0f;
  s.still_below_weight = still_below_weight(c);
  return s;
}

/// The samples `indices` started at their input points and spread over
/// `surface`: what a full run of positions: surface produces.
resample_detail::SpreadSamples spread_from_inputs(const resample_detail::SurfaceFit& surface,
                                                  std::span<const std::uint32_t> indices,
                                                  const resample_detail::SpreadSettings& settings) {
  resample_detail::SpreadSamples samples = resample_detail::samples_at_inputs(surface, indices, settings);
  resample_detail::spread_on_surface(surface, settings, samples);
  return samples;
}

/// positions: surface for a whole cloud (unit normals): spreads the samples
/// `out.indices` and fills out.positions / out.normals.
void spread_output(const Surfels& cloud, const SpectralSamplerConfig& c, SpectralSampling& out) {
  const float sigma_p_m = out.sigma_p_mm * 1e-3f;
  const resample_detail::SurfaceFit surface(cloud, c.surface_fit_radius * sigma_p_m);
  resample_detail::SpreadSamples samples = spread_from_inputs(surface, out.indices, spread_settings(c, sigma_p_m));
  out.positions = std::move(samples.positions);
  out.normals = std::move(samples.normals);
}

}  // namespace

Surfels sampled_points(const Surfels& cloud, const SpectralSampling& sampling) {
  Surfels out = cloud.select(sampling.indices);
  if (!sampling.positions.empty()) {
    if (sampling.positions.size() != sampling.indices.size() || sampling.normals.size() != sampling.indices.size())
      precondition_failed("sampled_points: {} positions and {} normals for {} samples", sampling.positions.size(),
                          sampling.normals.size(), sampling.indices.size());
    out.positions = sampling.positions;
    out.normals = sampling.normals;
  }
  return out;
}

SpectralSamplerConfig SpectralSamplerConfig::from_config(const ConfigNode& node) {
  SpectralSamplerConfig c;
  node.read("sigma_n", c.sigma_n);
  node.read("sigma_c_rgb", c.sigma_c_rgb);
  node.read("max_neighbours", c.max_neighbours);
  node.read_enum("arithmetic", c.arithmetic,
                 {{"float", SpectralArithmetic::kFloat}, {"double", SpectralArithmetic::kDouble}});
  node.read("seed", c.seed);
  node.read("pilot_min_points", c.pilot_min_points);
  node.read_enum("relaxation", c.relaxation, {{"none", SpectralRelaxation::kNone}, {"delta", SpectralRelaxation::kDelta}});
  node.read_enum("positions", c.positions, {{"input", SpectralPositions::kInput}, {"surface", SpectralPositions::kSurface}});
  node.read_enum("selection", c.selection,
                 {{"threshold", SpectralSelection::kThreshold},
                  {"greedy", SpectralSelection::kGreedy},
                  {"elimination", SpectralSelection::kElimination}});
  for_each_ranged_setting(c, [&node](const char* key, auto& value, const ValueRange& range) {
    node.read_in_range(key, value, range);
  });
  return c;
}

std::size_t SampleTarget::resolve(std::size_t input_size) const {
  if (count > 0) return count;
  if (ratio > 0.0) return std::max<std::size_t>(1, static_cast<std::size_t>(std::llround(ratio * static_cast<double>(input_size))));
  return 0;
}

SpectralSampler::SpectralSampler(SpectralSamplerConfig config) : config_(config) { check_config(config_); }

std::vector<std::uint32_t> SpectralSampler::processing_order(std::size_t input_size) const {
  std::vector<std::uint32_t> order(input_size);
  std::iota(order.begin(), order.end(), 0u);
  // Fisher-Yates with our own index draw: std::shuffle's use of the engine is
  // implementation-defined, this is the same on every standard library.
  std::mt19937_64 rng(config_.seed);
  for (std::size_t i = input_size; i > 1; --i) {
    const std::size_t j = static_cast<std::size_t>(rng() % i);
    std::swap(order[i - 1], order[j]);
  }
  return order;
}

SpectralSampling SpectralSampler::at_scale(const Surfels& cloud_in, float sigma_p_mm, const ProgressFn& progress) const {
  const auto t0 = std::chrono::steady_clock::now();
  validate_cloud(cloud_in, "spectral sampler");
  if (!(sigma_p_mm > 0.0f)) fail(ErrorCode::kInput, "spectral sampler: sigma_p_mm must be > 0, got {}", sigma_p_mm);
  Surfels storage;
  const Surfels& cloud = with_unit_normals(cloud_in, storage);
  const std::vector<std::uint32_t> order = processing_order(cloud.size());
  // No grid headroom at a fixed scale, the grid IncrementalSpectralSampler
  // uses too: the pass never depends on the grid, but the relaxation moves a
  // sample within its grid cell, so both must share the grid to agree.
  SpectralEngine engine(cloud, config_, sigma_p_mm * 1e-3f, order, 1.0f);
  select_at_tau(engine, config_, all_candidates(engine), progress);
  SpectralSampling out;
  out.threshold_count = engine.sample_count();  // the engine's own count (== indices.size(), tested)
  engine.relax({}, relaxation_sweeps(config_), config_.relaxation_step_radius);
  relax_still_samples(engine, config_, spreads(config_, cloud), {});
  out.indices = engine.sample_indices();
  out.sigma_p_mm = sigma_p_mm;
  out.threshold_passes = 1;
  if (spreads(config_, cloud)) spread_output(cloud, config_, out);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

SpectralSampling SpectralSampler::operator()(const Surfels& cloud_in, const SampleTarget& target,
                                             const ProgressFn& progress) const {
  const auto t0 = std::chrono::steady_clock::now();
  SpectralSampling out;
  PhaseRecorder phases(out.phases);
  validate_cloud(cloud_in, "spectral sampler");
  if (target.count == 0 && target.ratio != 0.0 && !(target.ratio > 0.0 && target.ratio <= 1.0))
    fail(ErrorCode::kInput, "spectral sampler: target ratio must be in (0, 1], got {}", target.ratio);
  const std::size_t final_count = target.resolve(cloud_in.size());
  if (final_count == 0) return at_scale(cloud_in, config_.sigma_p_mm, progress);
  if (final_count > cloud_in.size())
    fail(ErrorCode::kInput, "spectral sampler: target of {} samples exceeds the {} input points", final_count,
         cloud_in.size());
  Surfels storage;
  const Surfels& cloud = with_unit_normals(cloud_in, storage);
  const std::vector<std::uint32_t> order = processing_order(cloud.size());
  phases.record("validate", nullptr);

  const std::size_t wanted = std::min(cloud.size(), static_cast<std::size_t>(std::llround(
                                                        static_cast<double>(final_count) * (1.0 + config_.oversample_rel))));
  // Initial sigma_p from the flat-region density (design note 2.3, 4.5).
  double sigma = std::sqrt(density_per_sigma2(config_.tau) * effective_area_m2(cloud, order) / static_cast<double>(wanted));
  phases.record("area", nullptr);
  const double tolerance = config_.target_tolerance_rel * static_cast<double>(wanted);
  double prev_log_sigma = 0.0, prev_log_count = 0.0;
  bool have_prev = false;
  // Secant on log count vs log sigma (slope ~ -2 for a surface), clamped to
  // a plausible slope.
  // Each step aims half a tolerance below the target: a pass that lands in
  // [-tolerance, 0] is closed by a top-up that only visits rejected points
  // until the count is reached (a few percent of a pass), while any excess
  // needs a trim whose leave-one-out Delta of every sample costs about half a
  // pass whatever the excess.
  const double aim = static_cast<double>(wanted) - 0.5 * tolerance;
  auto secant = [&](double log_sigma, double log_count) {
    double slope = -2.0;
    if (have_prev && std::abs(log_sigma - prev_log_sigma) > 1e-9)
      slope = std::clamp((log_count - prev_log_count) / (log_sigma - prev_log_sigma), -4.0, -0.5);
    prev_log_sigma = log_sigma;
    prev_log_count = log_count;
    have_prev = true;
    return std::exp(log_sigma + (std::log(aim) - log_count) / slope);
  };
  float headroom = SpectralEngine::kScaleHeadroom;
  if (config_.pilot_min_points > 0 && cloud.size() >= config_.pilot_min_points) {
    PilotSubset pilot = pilot_subset(cloud, order, kPilotBlockRadii * config_.neighbourhood_radius * sigma,
                                     config_.pilot_block_stride);
    auto pilot_engine = std::make_unique<SpectralEngine>(pilot.cloud, config_, static_cast<float>(sigma), pilot.order);
    for (std::uint32_t round = 0; round < kPilotRounds; ++round) {
      if (!pilot_engine->rescale(static_cast<float>(sigma)))
        pilot_engine = std::make_unique<SpectralEngine>(pilot.cloud, config_, static_cast<float>(sigma), pilot.order);
      pilot_engine->threshold_pass(all_candidates(*pilot_engine), config_.tau, Visibility::kEarlierRank, kNoLimit, {},
                                   "", 0.0, 0.0);
      mark_interior(pilot, config_.neighbourhood_radius * sigma);
      std::size_t points = 0, samples = 0;
      for (std::uint32_t local = 0; local < pilot_engine->size(); ++local) {
        if (!pilot.interior[pilot_engine->input_of(local)]) continue;
        ++points;
        samples += pilot_engine->is_sample(local);
      }
      if (points == 0 || samples == 0) break;  // blocks too coarse for this cloud: search with full passes
      const double predicted = static_cast<double>(samples) * static_cast<double>(cloud.size()) / static_cast<double>(points);
      phases.record("pilot", pilot_engine.get(), static_cast<float>(sigma * 1e3));
      out.phases.back().samples = static_cast<std::size_t>(predicted);
      const bool close = std::abs(predicted - aim) <= 0.25 * tolerance;
      sigma = secant(std::log(sigma), std::log(predicted));
      headroom = SpectralEngine::kPredictedHeadroom;
      if (close) break;
    }
  }
  auto engine = std::make_unique<SpectralEngine>(cloud, config_, static_cast<float>(sigma), order, headroom);
  phases.record("grid", nullptr);
  phases.mark(engine.get());
  double lo_sigma = 0.0, hi_sigma = 0.0;  // lo: too many samples; hi: too few (0 = unknown)
  const double passes = config_.target_max_passes + 1.0;
  const bool greedy = config_.selection == SpectralSelection::kGreedy;
  const bool elimination = config_.selection == SpectralSelection::kElimination;
  // Greedy and elimination take the exact count themselves, so they need
  // only a sigma_p: the pilot's prediction suffices where there was one.
  const bool search = !(greedy || elimination) || headroom != SpectralEngine::kPredictedHeadroom;
  for (std::uint32_t pass = 0; search && pass < config_.target_max_passes; ++pass) {
    if (!engine->rescale(static_cast<float>(sigma)))
      engine = std::make_unique<SpectralEngine>(cloud, config_, static_cast<float>(sigma), order);
    engine->threshold_pass(all_candidates(*engine), config_.tau, Visibility::kEarlierRank, kNoLimit, progress,
                           "spectral sampling", pass / passes, (pass + 1) / passes);
    ++out.threshold_passes;
    phases.record("pass", engine.get(), static_cast<float>(sigma * 1e3));
    const std::size_t count = engine->sample_count();
    if (std::abs(static_cast<double>(count) - static_cast<double>(wanted)) <= tolerance) break;
    if (count > wanted) lo_sigma = std::max(lo_sigma, sigma);
    else hi_sigma = hi_sigma == 0.0 ? sigma : std::min(hi_sigma, sigma);
    // Secant step, kept strictly inside the bracket.
    double next = secant(std::log(sigma), std::log(std::max<double>(count, 1.0)));
    if (lo_sigma > 0.0 && hi_sigma > 0.0 && !(next > lo_sigma && next < hi_sigma)) next = std::sqrt(lo_sigma * hi_sigma);
    if (pass + 1 < config_.target_max_passes) sigma = next;
  }
  if (greedy) {
    // At the engine's sigma_p: the pilot's prediction, or the searched pass's
    // (whose samples are dropped).
    engine->clear_samples();
    report(progress, (passes - 1.0) / passes, "spectral greedy selection");
    engine->greedy_select(all_candidates(*engine), final_count, -1.0f);
    phases.record("greedy", engine.get(), static_cast<float>(engine->sigma_p_m() * 1e3));
    report(progress, 1.0, "spectral greedy selection");
  } else if (elimination) {
    engine->clear_samples();
    report(progress, (passes - 1.0) / passes, "spectral sample elimination");
    engine->eliminate(all_candidates(*engine), final_count, -1.0f, config_.elimination_pool_fraction);
    // A pool smaller than the count: all of it stays, and the rest is
    // eliminated from the other points, with the pool as fixed neighbours.
    if (engine->sample_count() < final_count) engine->eliminate(all_candidates(*engine), final_count, -1.0f, 1.0f);
    phases.record("eliminate", engine.get(), static_cast<float>(engine->sigma_p_m() * 1e3));
    report(progress, 1.0, "spectral sample elimination");
  }
  out.sigma_p_mm = static_cast<float>(engine->sigma_p_m() * 1e3);
  out.threshold_count = engine->sample_count();

  if (greedy || elimination) {
    // Greedy and elimination stopped at the exact count.
  } else if (engine->sample_count() < final_count) {
    // Top-up: rejected points in processing order against all samples, with a
    // threshold lowered step by step until the count is reached.
    report(progress, (passes - 1.0) / passes, "spectral top-up");
    float tau = config_.tau;
    while (engine->sample_count() < final_count) {
      tau -= config_.top_up_tau_step;
      std::vector<std::uint32_t> rest;
      for (const std::uint32_t q : engine->local_order())
        if (!engine->is_sample(q)) rest.push_back(q);
      if (tau <= 0.0f) {
        // Only exact duplicates can be left with Delta ~ 0: take them in order.
        engine->threshold_pass(rest, -1.0f, Visibility::kAll, final_count, {}, "", 0.0, 0.0);
        break;
      }
      engine->threshold_pass(rest, tau, Visibility::kAll, final_count, {}, "", 0.0, 0.0);
    }
    out.topped_up = engine->sample_count() - out.threshold_count;
    phases.record("top-up", engine.get());
    report(progress, 1.0, "spectral top-up");
  } else if (engine->sample_count() > final_count) {
    report(progress, (passes - 1.0) / passes, "spectral trim");
    out.trimmed = engine->trim_to(final_count);
    phases.record("trim", engine.get());
    report(progress, 1.0, "spectral trim");
  }
  if (const std::uint32_t sweeps = relaxation_sweeps(config_); sweeps > 0) {
    engine->relax({}, sweeps, config_.relaxation_step_radius);
    phases.record("relax", engine.get());
  }
  if (spreads(config_, cloud) && config_.surface_still_sweeps > 0) {
    relax_still_samples(*engine, config_, true, {});
    phases.record("relax still", engine.get());
  }
  out.indices = engine->sample_indices();
  phases.record("output", nullptr);
  if (spreads(config_, cloud)) {
    spread_output(cloud, config_, out);
    phases.record("surface", nullptr);
    out.phases.back().samples = out.indices.size();
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

// ---------------------------------------------------------------------------
// IncrementalSpectralSampler

struct IncrementalSpectralSampler::Impl {
  SpectralSamplerConfig config;
  std::uint32_t halo_cells = 0;
  std::unique_ptr<SpectralEngine> engine;
  std::vector<std::uint8_t> last_region;       ///< input-indexed mask of the last region
  std::vector<std::uint32_t> region_inputs;    ///< input indices set in last_region
  std::vector<std::uint32_t> samples;          ///< current selection, input indices ascending
  resample_detail::StampSet dirty_cells;       ///< grid cells holding points of the current update
  // positions: surface only: the spreading's settings at this sampler's
  // sigma_p, the surface the samples lie on (its own copy of the cloud, its
  // weights kept up to date), and the samples' surface points, one per entry
  // of `samples`.
  resample_detail::SpreadSettings spread_settings;
  std::unique_ptr<resample_detail::SurfaceFit> surface;
  resample_detail::SpreadSamples spread;
};

IncrementalSpectralSampler::IncrementalSpectralSampler(const Surfels& cloud_in, SpectralSamplerConfig config,
                                                       float sigma_p_mm, std::uint32_t halo_cells)
    : impl_(std::make_unique<Impl>()) {
  check_config(config);
  validate_cloud(cloud_in, "incremental spectral sampler");
  if (!(sigma_p_mm > 0.0f))
    fail(ErrorCode::kInput, "incremental spectral sampler: sigma_p_mm must be > 0, got {}", sigma_p_mm);
  Surfels storage;
  const Surfels& cloud = with_unit_normals(cloud_in, storage);
  impl_->config = config;
  impl_->halo_cells = halo_cells;
  const SpectralSampler sampler(config);
  const std::vector<std::uint32_t> order = sampler.processing_order(cloud.size());
  // No grid headroom at a fixed scale: cells of exactly one neighbourhood
  // radius, so halo_cells counts radii. The selection never depends on the
  // grid, so this state is still bit-identical to SpectralSampler::at_scale's.
  impl_->engine = std::make_unique<SpectralEngine>(cloud, config, sigma_p_mm * 1e-3f, order, 1.0f);
  select_at_tau(*impl_->engine, config, impl_->engine->local_order(), {});
  impl_->engine->relax({}, relaxation_sweeps(config), config.relaxation_step_radius);
  relax_still_samples(*impl_->engine, config, spreads(config, cloud), {});
  impl_->last_region.assign(cloud.size(), 0);
  impl_->samples = impl_->engine->sample_indices();
  impl_->dirty_cells = resample_detail::StampSet(impl_->engine->cell_count());
  if (spreads(config, cloud)) {
    const float sigma_p_m = sigma_p_mm * 1e-3f;
    impl_->surface = std::make_unique<resample_detail::SurfaceFit>(cloud, config.surface_fit_radius * sigma_p_m);
    impl_->spread_settings = spread_settings(config, sigma_p_m);
    impl_->spread = spread_from_inputs(*impl_->surface, impl_->samples, impl_->spread_settings);
    // Built like a full run, then updated with the incremental step count.
    impl_->spread_settings.iterations = config.surface_incremental_iterations;
  }
}

IncrementalSpectralSampler::~IncrementalSpectralSampler() = default;
IncrementalSpectralSampler::IncrementalSpectralSampler(IncrementalSpectralSampler&&) noexcept = default;
IncrementalSpectralSampler& IncrementalSpectralSampler::operator=(IncrementalSpectralSampler&&) noexcept = default;

std::vector<std::uint32_t> IncrementalSpectralSampler::samples() const { return impl_->samples; }

std::vector<glm::vec3> IncrementalSpectralSampler::sample_positions() const { return impl_->spread.positions; }

std::vector<glm::vec3> IncrementalSpectralSampler::sample_normals() const { return impl_->spread.normals; }

std::vector<glm::u8vec3> IncrementalSpectralSampler::sample_colors() const {
  std::vector<glm::u8vec3> out;
  if (!impl_->surface || !impl_->surface->has_colours()) return out;
  out.reserve(impl_->spread.size());
  for (const glm::vec3& c : impl_->spread.colours)
    out.emplace_back(glm::round(glm::clamp(c, 0.0f, 1.0f) * 255.0f));
  return out;
}

float IncrementalSpectralSampler::cell_size_m() const { return impl_->engine->cell_size_m(); }

std::vector<std::uint8_t> IncrementalSpectralSampler::last_region_mask() const { return impl_->last_region; }

void IncrementalSpectralSampler::spread_region(std::span<const std::uint32_t> merged,
                                               std::span<const std::uint32_t> fresh) {
  // The kept samples keep their surface points bit for bit (fixed
  // neighbours); the region's new samples start at their input points and
  // are spread against them, as the full run spreads every sample.
  resample_detail::SpreadSamples fresh_points =
      resample_detail::samples_at_inputs(*impl_->surface, fresh, impl_->spread_settings);
  resample_detail::SpreadSamples next;
  next.resize(merged.size());
  std::vector<std::uint8_t> movable(merged.size(), 0);
  // In blocks, in parallel: each block finds where it starts in the fresh
  // and the old lists by binary search (all three ascending), then merges.
  const std::span<const std::uint32_t> old = impl_->samples;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, merged.size(), 16384), [&](const tbb::blocked_range<std::size_t>& r) {
    const std::uint32_t first = merged[r.begin()];
    std::size_t fresh_k = static_cast<std::size_t>(std::lower_bound(fresh.begin(), fresh.end(), first) - fresh.begin());
    std::size_t old_k = static_cast<std::size_t>(std::lower_bound(old.begin(), old.end(), first) - old.begin());
    for (std::size_t k = r.begin(); k != r.end(); ++k) {
      const std::uint32_t i = merged[k];
      const bool is_fresh = fresh_k < fresh.size() && fresh[fresh_k] == i;
      const resample_detail::SpreadSamples* from = &fresh_points;
      std::size_t at = fresh_k;
      if (is_fresh) {
        ++fresh_k;
        movable[k] = 1;
      } else {
        while (old[old_k] != i) ++old_k;  // both ascending: the kept sample is ahead
        from = &impl_->spread;
        at = old_k;
      }
      next.positions[k] = from->positions[at], next.normals[k] = from->normals[at];
      next.colours[k] = from->colours[at], next.weights[k] = from->weights[at];
    }
  });
  resample_detail::spread_on_surface(*impl_->surface, impl_->spread_settings, next, movable);
  impl_->spread = std::move(next);
}

IncrementalUpdate IncrementalSpectralSampler::update_weights(std::span<const std::uint32_t> indices,
                                                             std::span<const float> weights) {
  const auto t0 = std::chrono::steady_clock::now();
  SpectralEngine& engine = *impl_->engine;
  if (indices.size() != weights.size())
    fail(ErrorCode::kInput, "incremental spectral sampler: {} indices but {} weights", indices.size(), weights.size());
  for (std::size_t k = 0; k < indices.size(); ++k) {
    if (indices[k] >= engine.size())
      fail(ErrorCode::kInput, "incremental spectral sampler: index {} out of range (cloud of {} points)", indices[k],
           engine.size());
    if (!(weights[k] > 0.0f && weights[k] <= 1.0f))
      fail(ErrorCode::kInput, "incremental spectral sampler: weight {} of point {} outside (0, 1]", weights[k],
           indices[k]);
  }
  IncrementalUpdate stats;
  stats.changed_points = indices.size();
  // Only the changed points' own acceptance depends on their weight (per-query
  // scale, A2), so the dirty cells are theirs, each listed once.
  // The points' records are scattered over the cloud's arrays: their local
  // ids are looked up first (independent loads), and each record is asked
  // for a few iterations ahead of its write.
  impl_->dirty_cells.clear();
  std::vector<std::uint32_t> dirty;
  std::vector<std::uint32_t> locals(indices.size());
  for (std::size_t k = 0; k < indices.size(); ++k) locals[k] = engine.local_of(indices[k]);
  constexpr std::size_t kAhead = 8;
  for (std::size_t k = 0; k < locals.size(); ++k) {
    if (k + kAhead < locals.size()) engine.prefetch_point(locals[k + kAhead]);
    engine.set_weight(locals[k], weights[k]);
    if (impl_->surface) impl_->surface->set_weight(indices[k], weights[k]);
    const std::uint32_t cell = engine.cell_of(locals[k]);
    if (impl_->dirty_cells.insert(cell)) dirty.push_back(cell);
  }
  const std::vector<std::uint32_t> region = engine.dilate(dirty, impl_->halo_cells);
  std::vector<std::uint32_t> candidates;
  // Everything below is proportional to the region (and one merge over the
  // sample list), never to the cloud: the mask is cleared through the list
  // of the indices the previous update set.
  for (const std::uint32_t i : impl_->region_inputs) impl_->last_region[i] = 0;
  impl_->region_inputs.clear();
  for (const std::uint32_t cell : region) {
    stats.removed += engine.clear_cell(cell);
    const auto [begin, end] = engine.cell_points(cell);
    for (std::uint32_t local = begin; local < end; ++local) {
      candidates.push_back(local);
      const std::uint32_t input = engine.input_of(local);
      impl_->last_region[input] = 1;
      impl_->region_inputs.push_back(input);
    }
  }
  // Processing order = rank order; local ids are not in rank order across
  // cells. Radix sort by rank (a comparison sort of these 10^4-10^5 keys was
  // a tenth of an update, mostly mispredicted branches).
  {
    std::vector<std::uint32_t> ranks(candidates.size());
    for (std::size_t k = 0; k < candidates.size(); ++k) ranks[k] = engine.rank_of(candidates[k]);
    resample_detail::radix_sort_by_key(ranks, candidates, static_cast<std::uint32_t>(std::bit_width(engine.size())));
  }
  stats.region_cells = region.size();
  stats.region_points = candidates.size();
  stats.added = select_at_tau(engine, impl_->config, candidates, {});
  // The same relaxation as the full run, over the region's samples only,
  // with the samples outside as fixed sites (so they stay bit for bit).
  if (!region.empty()) {
    engine.relax(region, relaxation_sweeps(impl_->config), impl_->config.relaxation_step_radius);
    relax_still_samples(engine, impl_->config, impl_->surface != nullptr, region);
  }
  // The selection: the old one outside the region, merged with the region's new samples.
  std::vector<std::uint32_t> fresh;
  fresh.reserve(stats.added);
  for (const std::uint32_t local : candidates)
    if (engine.is_sample(local)) fresh.push_back(engine.input_of(local));
  resample_detail::radix_sort(fresh, static_cast<std::uint32_t>(std::bit_width(engine.size())));
  std::vector<std::uint32_t> kept;
  kept.reserve(impl_->samples.size() - stats.removed + fresh.size());
  for (const std::uint32_t i : impl_->samples)
    if (!impl_->last_region[i]) kept.push_back(i);
  std::vector<std::uint32_t> merged(kept.size() + fresh.size());
  std::merge(kept.begin(), kept.end(), fresh.begin(), fresh.end(), merged.begin());
  if (impl_->surface) spread_region(merged, fresh);
  impl_->samples = std::move(merged);
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return stats;
}

}  // namespace facestream
