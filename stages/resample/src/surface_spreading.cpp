// Surface spreading (issue 26, `positions: surface`).
//
// Why: the threshold pass and the Delta sweeps choose among the input
// points, and a hexagonal packing snapped to i.i.d. points ten times as
// dense scores only 0.80 on the evenness scale (measured on branch
// issue-26-lloyd); WLOP reaches 0.88 by placing new points. So after the
// selection each sample is moved continuously over the surface.
//
// The scheme (a LOP/WLOP-style repulsion, Lipman et al. 2007, Huang et al.
// 2009, in the sampler's kernel metric):
//  - Kernel distance between samples a and b:
//      d^2 = |p_a - p_b|^2 / (sigma_p (w_a + w_b) / 2)^2
//            + |n_a - n_b|^2 / sigma_n^2 + |c_a - c_b|^2 / sigma_c^2,
//    the sampler's metric with the pair's mean positional scale, so a
//    w = 0.5 region keeps four times the density of w = 1, and the normal and
//    colour terms weaken the push across creases and colour edges, keeping
//    the extra samples the selection placed there.
//  - One step moves a sample by `step` times the weighted mean of its
//    offsets from its neighbours within `reach`, weights exp(-s d^2): the
//    nearest neighbours dominate, a sample crowded on one side moves away from
//    it, and a sample in a hexagonal neighbourhood stays (the offsets cancel).
//    Normalising by the weights makes the step scale-free: the same fraction
//    of the local spacing at any density.
//  - The move is kept in the sample's tangent plane, then projected onto the
//    surface: the plane through the Gaussian mean of the input points within
//    `fit_radius` (kernel units at the sample's scale) with their mean
//    normal, each input point weighted also by how well its normal agrees
//    with the sample's (RIMLS-like; a plain plane fit across the lip line
//    pulled the samples into the crease and cost the lips ~6 dB in Fig. 4).
//    The normal, the kernel colour and the weight are read there too.
//    A move whose projection has no input point near (past the boundary of
//    the scan) is not taken, so samples never leave the surface; nor is one
//    into a region of another feature weight (the nearest input point's), so
//    each region keeps its samples.
//  - Samples of a feature weight below `still_below_weight` (by default the
//    w = 0.5 features) never move and stay their input points with their own
//    normals; they push the others as fixed neighbours. Spreading inside a
//    feature region evens out the extra samples the selection's normal and
//    colour terms put on brow hairs, lid creases and the lip line: at 15 %
//    that cost the Fig. 4 features 3.8 dB, and 4 steps instead of 16 still
//    3.0 dB, so it is where the samples sit, not how far they went.
//  - Heavy-ball momentum: a step adds `momentum` times the sample's last
//    move, before the tangent projection and the max_move clamp. The
//    repulsion's slow modes (crowding that must travel across many
//    spacings) then settle in fewer steps: 32 steps at 0.7 are as even as
//    64 without (README, "Evenness").
//  - Jacobi steps: every sample's move is computed from the previous step's
//    positions and written to its own slot, so the result is the same for
//    any thread count and any partition. Only the samples that move and the
//    fixed ones near them take part, so an incremental update costs in
//    proportion to its region.
//  - Where the time goes, and the caches that keep it low (none changes
//    which points a sum runs over, only its order, fixed and thread-
//    independent): a mover's neighbours come from Verlet lists
//    (NeighbourLists: built with a skin, rebuilt when too many samples have
//    outrun it), and its fit from the input points cached around it
//    (SurfaceFit::gather, renewed when it moves past a skin), not from grid
//    lookups each step (the fit's 2^3 cells held ~5x the points of its
//    ball, and the samples' grid was rebuilt every step): the same steps
//    take 0.7x the CPU time.
#include "surface_spreading.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace facestream::resample_detail {

namespace {

/// A projection whose nearest input point is farther than this many sigma_p w
/// lies off the scan (past its boundary or across a hole): the nearest input
/// point of a point on the scan is ~0.2 sigma_p away at 10-15 % kept (0.3
/// instead: 0.01 less even on a flat patch, moves into gaps of the input refused).
constexpr float kOffSurfaceRel = 0.5f;
/// SurfaceFit's grid cells, in fit radii: twice the largest radius, so a
/// query visits 2^3 cells, not 3^3 (cells of one radius, with the cells off
/// the ball skipped, cost 20 % more: the lookups, not the points, decide).
constexpr float kFitCellRel = 2.0f;
/// A mover's cached input points (for the fit) reach this many kernel units
/// (at its scale) past the fit radius; the list holds until the sample has
/// moved that far from where it was gathered.
constexpr float kFitSkinRel = 0.2f;
/// The movers' neighbour lists (Verlet lists) reach this many sigma_p past
/// the repulsion's reach (NeighbourLists).
constexpr float kNeighbourSkinRel = 0.5f;
/// NeighbourLists are rebuilt once more than this share of the movers has
/// moved half the skin since the last build.
constexpr float kFastShare = 0.05f;

/// Calls emit(j) for every point j of `grid` (built over `at`) strictly
/// within `radius` of `p` for which keep(j) holds, in the grid's fixed
/// order: the one ball query behind every list NeighbourLists keeps.
template <typename Keep, typename Emit>
void for_each_within(const PointGrid& grid, std::span<const glm::vec3> at, const glm::vec3& p, float radius, Keep&& keep,
                     Emit&& emit) {
  const float radius2 = radius * radius;
  grid.for_each_near(p, radius, [&](std::uint32_t j) {
    const glm::vec3 d = p - at[j];
    if (glm::dot(d, d) < radius2 && keep(j)) emit(j);
  });
}

/// The candidate neighbours of the movers, kept over the steps (Verlet
/// lists): each mover's list holds the samples within its reach plus a skin
/// when the lists were built. A pair's distance changes by at most the two
/// samples' moves since, so a pair of samples that have both moved less than
/// half the skin is on its list while within reach. The few samples that
/// move farther (0.1 % still move ~0.2 sigma_p a step after 60 steps, so a
/// global test alone would rebuild every step) are "fast": their pairs are
/// found each step from where they are now, in the build's grid, until
/// there are too many of them and all lists are rebuilt. Every list, base
/// and extra, is in ascending sample order, and for_each() visits the
/// same candidates in the same order whatever the skin or the build times
/// were, up to those out of reach, which the caller drops: neither threads
/// nor the skin change a result.
class NeighbourLists {
 public:
  /// `movers`: positions (ascending) in the active samples of the samples
  /// that move, of `active_count` active ones; `reach_m`: the repulsion's
  /// reach at w = 1 (metres); `skin_m`: the lists' skin (metres).
  NeighbourLists(std::span<const std::uint32_t> movers, std::size_t active_count, float reach_m, float skin_m)
      : movers_(movers), reach_m_(reach_m), skin_m_(skin_m), mover_of_(active_count, kNone), near_(movers.size()) {
    for (std::uint32_t t = 0; t < movers.size(); ++t) mover_of_[movers[t]] = t;
  }

  /// Brings the lists up to date with the active samples' positions `pos`
  /// and weights `wt` (before every step).
  void update(std::span<const glm::vec3> pos, std::span<const float> wt) {
    if (!built_) return rebuild(pos, wt);
    fast_.assign(pos.size(), 0);
    const float slow2 = 0.49f * 0.49f * skin_m_ * skin_m_;  // 0.49: float rounding must not drop a pair on the rim
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, movers_.size(), 4096), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t t = r.begin(); t != r.end(); ++t) {
        const std::uint32_t a = movers_[t];
        const glm::vec3 d = pos[a] - built_at_[a];
        fast_[a] = glm::dot(d, d) >= slow2;
      }
    });
    fast_ids_.clear();
    for (const std::uint32_t a : movers_)
      if (fast_[a]) fast_ids_.push_back(a);
    if (static_cast<float>(fast_ids_.size()) > kFastShare * static_cast<float>(movers_.size())) return rebuild(pos, wt);
    find_fast_pairs(pos, wt);
  }

  /// Calls fn(j) for every candidate neighbour j (a position in the active
  /// samples) of mover `t`, ascending: a superset of those within its reach.
  template <typename Fn>
  void for_each(std::size_t t, Fn&& fn) const {
    const std::uint32_t a = movers_[t];
    if (fast_[a]) {
      for (const std::uint32_t j : own_[fast_index_[a]]) fn(j);
      return;
    }
    // The base list without the fast samples, merged with the fast ones near.
    const std::vector<std::uint32_t>& base = near_[t];
    const std::uint32_t* extra = extra_.data() + extra_begin_[t];
    const std::uint32_t* const extra_end = extra_.data() + extra_begin_[t + 1];
    for (const std::uint32_t j : base) {
      if (fast_[j]) continue;
      for (; extra != extra_end && *extra < j; ++extra) fn(*extra);
      fn(j);
    }
    for (; extra != extra_end; ++extra) fn(*extra);
  }

 private:
  static constexpr std::uint32_t kNone = 0xffffffffu;
  /// Reach of the pairs of active sample `a` (w <= 1: at most reach_m_).
  float reach_of(std::span<const float> wt, std::uint32_t a) const { return reach_m_ * (wt[a] + 1.0f) * 0.5f; }

  void rebuild(std::span<const glm::vec3> pos, std::span<const float> wt) {
    built_ = true;
    built_at_.assign(pos.begin(), pos.end());
    fast_.assign(pos.size(), 0);
    fast_ids_.clear();
    const Bounds b = bounds_of(pos);
    // Cells twice the longest query radius: a query visits 2^3 cells.
    grid_.build(pos, clamp_cell_size(2.0f * (reach_m_ + skin_m_), b.diagonal()), b.min);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, movers_.size(), 128), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t t = r.begin(); t != r.end(); ++t) {
        const std::uint32_t a = movers_[t];
        std::vector<std::uint32_t>& list = near_[t];
        list.clear();
        for_each_within(grid_, pos, pos[a], reach_of(wt, a) + skin_m_, [a](std::uint32_t j) { return j != a; },
                        [&list](std::uint32_t j) { list.push_back(j); });
        std::sort(list.begin(), list.end());
      }
    });
    extra_.clear();
    extra_begin_.assign(movers_.size() + 1, 0);
  }

  /// The lists of the fast samples and the fast samples near each slow mover.
  void find_fast_pairs(std::span<const glm::vec3> pos, std::span<const float> wt) {
    const std::size_t f_count = fast_ids_.size();
    fast_index_.resize(pos.size());
    std::vector<glm::vec3> fast_pos(f_count);
    for (std::uint32_t f = 0; f < f_count; ++f) fast_index_[fast_ids_[f]] = f, fast_pos[f] = pos[fast_ids_[f]];
    if (f_count > 0) {
      const Bounds b = bounds_of(fast_pos);
      fast_grid_.build(fast_pos, clamp_cell_size(2.0f * reach_m_, b.diagonal()), b.min);
    }
    own_.resize(std::max(own_.size(), f_count));
    near_fast_.resize(std::max(near_fast_.size(), f_count));
    // A slow sample lies within half the skin of where it was at the build.
    const float half_skin = 0.5f * skin_m_;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, f_count, 16), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t f = r.begin(); f != r.end(); ++f) {
        const std::uint32_t a = fast_ids_[f];
        const glm::vec3 p = pos[a];
        // Its own candidates: the slow samples whose build positions lie
        // within its reach plus half the skin, and the fast ones within reach.
        std::vector<std::uint32_t>& own = own_[f];
        own.clear();
        for_each_within(grid_, built_at_, p, reach_of(wt, a) + half_skin, [this](std::uint32_t j) { return !fast_[j]; },
                        [&own](std::uint32_t j) { own.push_back(j); });
        for_each_within(fast_grid_, fast_pos, p, reach_of(wt, a), [&](std::uint32_t g) { return fast_ids_[g] != a; },
                        [&](std::uint32_t g) { own.push_back(fast_ids_[g]); });
        std::sort(own.begin(), own.end());
        // The slow movers it may reach.
        std::vector<std::uint32_t>& reached = near_fast_[f];
        reached.clear();
        for_each_within(grid_, built_at_, p, reach_m_ + half_skin,
                        [this](std::uint32_t j) { return !fast_[j] && mover_of_[j] != kNone; },
                        [&](std::uint32_t j) { reached.push_back(mover_of_[j]); });
      }
    });
    // Per slow mover, its fast neighbours, ascending (f ascends with the id).
    extra_begin_.assign(movers_.size() + 1, 0);
    for (std::size_t f = 0; f < f_count; ++f)
      for (const std::uint32_t t : near_fast_[f]) ++extra_begin_[t + 1];
    for (std::size_t t = 0; t < movers_.size(); ++t) extra_begin_[t + 1] += extra_begin_[t];
    extra_.resize(extra_begin_.back());
    std::vector<std::uint32_t> fill(extra_begin_.begin(), extra_begin_.end() - 1);
    for (std::size_t f = 0; f < f_count; ++f)
      for (const std::uint32_t t : near_fast_[f]) extra_[fill[t]++] = fast_ids_[f];
  }

  std::span<const std::uint32_t> movers_;
  float reach_m_, skin_m_;
  std::vector<std::uint32_t> mover_of_;  ///< active position -> mover index, kNone for fixed samples
  bool built_ = false;
  PointGrid grid_;                       ///< over built_at_
  std::vector<glm::vec3> built_at_;      ///< the active samples' positions at the last build
  std::vector<std::vector<std::uint32_t>> near_;  ///< per mover: within reach + skin at the build, ascending
  std::vector<std::uint8_t> fast_;       ///< per active sample: moved half the skin since the build
  std::vector<std::uint32_t> fast_ids_;  ///< the fast samples, ascending
  std::vector<std::uint32_t> fast_index_;  ///< active position -> index in fast_ids_ (fast samples only)
  PointGrid fast_grid_;                  ///< over the fast samples' positions now
  std::vector<std::vector<std::uint32_t>> own_;        ///< per fast sample: its candidates, ascending
  std::vector<std::vector<std::uint32_t>> near_fast_;  ///< per fast sample: the slow movers it may reach
  std::vector<std::uint32_t> extra_begin_, extra_;     ///< per slow mover: its fast candidates (CSR, ascending)
};

}  // namespace

SurfaceFit::SurfaceFit(const Surfels& cloud, float max_radius_m) : has_colours_(cloud.has_colors()) {
  const Bounds b = bounds_of(cloud.positions);
  grid_.build(cloud.positions, clamp_cell_size(kFitCellRel * max_radius_m, b.diagonal()), b.min);
  const std::size_t n = cloud.size();
  positions_.resize(n), normals_.resize(n), weights_.resize(n), input_of_.resize(n), slot_of_.resize(n);
  if (has_colours_) colours_.resize(n);
  std::uint32_t slot = 0;
  for (std::uint32_t cell = 0; cell < grid_.cell_count(); ++cell)
    for (const std::uint32_t i : grid_.points_in(cell)) {
      positions_[slot] = cloud.positions[i];
      normals_[slot] = cloud.normals[i];
      if (has_colours_) colours_[slot] = cloud.colors[i];
      weights_[slot] = weight_at(cloud, i);
      input_of_[slot] = i;
      slot_of_[i] = slot;
      ++slot;
    }
}

inline void SurfaceFit::add(std::uint32_t s, const glm::vec3& p, float r2, float inv_bw2, const glm::vec3& normal,
                            float inv_sigma_n2, Sums& sums) const {
  const glm::vec3 d = positions_[s] - p;
  const float e = glm::dot(d, d);
  if (e >= r2) return;
  const glm::vec3 dn = normals_[s] - normal;
  const float w = std::exp(-e * inv_bw2 - glm::dot(dn, dn) * inv_sigma_n2);
  sums.p += w * positions_[s];
  sums.n += w * normals_[s];
  if (has_colours_) sums.c += w * colour_at(s);
  sums.total += w;
  if (e < sums.nearest2 || (e == sums.nearest2 && input_of_[s] < sums.nearest))
    sums.nearest2 = e, sums.nearest = input_of_[s], sums.nearest_slot = s;
}

SurfaceFit::Fit SurfaceFit::finish(const glm::vec3& p, Sums& sums) const {
  Fit out;
  if (!(sums.total > 0.0f)) return out;
  const float n_len = glm::length(sums.n);
  if (!(n_len > 1e-6f)) return out;  // opposing normals (a thin sheet): no plane
  const glm::vec3 mean_p = sums.p / sums.total;
  out.normal = sums.n / n_len;
  out.position = p - glm::dot(p - mean_p, out.normal) * out.normal;
  out.colour = sums.c / sums.total;
  out.weight = weights_[sums.nearest_slot];
  out.nearest_m = std::sqrt(sums.nearest2);
  out.ok = true;
  return out;
}

SurfaceFit::Fit SurfaceFit::project(const glm::vec3& p, float radius_m, const glm::vec3& normal,
                                    float inv_sigma_n2) const {
  const float r2 = radius_m * radius_m;
  const float inv_bw2 = 4.0f / r2;  // Gaussian bandwidth radius / 2
  Sums sums;
  sums.nearest2 = r2;
  // Cells in a fixed order, each cell's points in input order: the sums are
  // the same on any thread.
  grid_.for_each_cell_near(p, radius_m, [&](std::uint32_t begin, std::uint32_t end) {
    for (std::uint32_t s = begin; s < end; ++s) add(s, p, r2, inv_bw2, normal, inv_sigma_n2, sums);
  });
  return finish(p, sums);
}

void SurfaceFit::gather(const glm::vec3& p, float radius_m, std::vector<std::uint32_t>& slots) const {
  slots.clear();
  const float r2 = radius_m * radius_m;
  grid_.for_each_cell_near(p, radius_m, [&](std::uint32_t begin, std::uint32_t end) {
    for (std::uint32_t s = begin; s < end; ++s) {
      const glm::vec3 d = positions_[s] - p;
      if (glm::dot(d, d) < r2) slots.push_back(s);
    }
  });
  std::sort(slots.begin(), slots.end());
}

SurfaceFit::Fit SurfaceFit::project_near(std::span<const std::uint32_t> slots, const glm::vec3& p, float radius_m,
                                         const glm::vec3& normal, float inv_sigma_n2) const {
  const float r2 = radius_m * radius_m;
  const float inv_bw2 = 4.0f / r2;
  Sums sums;
  sums.nearest2 = r2;
  for (const std::uint32_t s : slots) add(s, p, r2, inv_bw2, normal, inv_sigma_n2, sums);
  return finish(p, sums);
}

SpreadSamples samples_at_inputs(const SurfaceFit& surface, std::span<const std::uint32_t> indices,
                                const SpreadSettings& settings) {
  SpreadSamples s;
  s.resize(indices.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, indices.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t k = r.begin(); k != r.end(); ++k) {
      const std::uint32_t i = indices[k];
      const float w = surface.weight(i);
      if (w < settings.still_below_weight) {
        // A sample that never moves stays the input point, with its own
        // normal: the plane fit's smoothed normal cost the Fig. 4 features
        // 0.8 dB at 10 % (35.9 -> 35.2 dB), and skipping the fit is most of
        // an incremental update's saving.
        s.positions[k] = surface.position(i);
        s.normals[k] = surface.normal(i);
        s.colours[k] = surface.colour(i);
        s.weights[k] = w;
        continue;
      }
      const SurfaceFit::Fit f = surface.project(surface.position(i), settings.fit_radius * settings.sigma_p_m * w,
                                                surface.normal(i), settings.fit_inv_sigma_n2);
      // The point itself is always within its own radius, so the fit is ok
      // unless the neighbours' normals cancel; then keep the input point.
      s.positions[k] = f.ok ? f.position : surface.position(i);
      s.normals[k] = f.ok ? f.normal : surface.normal(i);
      s.colours[k] = surface.colour(i);
      s.weights[k] = w;
    }
  });
  return s;
}

std::size_t spread_on_surface(const SurfaceFit& surface, const SpreadSettings& settings, SpreadSamples& samples,
                              std::span<const std::uint8_t> movable) {
  const std::size_t n = samples.size();
  if (n == 0 || settings.iterations == 0) return 0;
  const bool all_move = movable.empty();
  const float sigma = settings.sigma_p_m;
  // w <= 1: the widest pair scale is sigma_p. Cells twice the query radius:
  // a query visits 2^3 cells, not 3^3 (the cell lookups, not the distance
  // tests, were most of a step).
  const float cell = 2.0f * settings.reach * sigma;
  const float reach2 = settings.reach * settings.reach;
  // Movers: asked to move and not of a weight kept still. A mover's weight
  // never changes (moves into another weight are refused), so this holds
  // through every step.
  std::vector<std::uint8_t> mover_flag(n);
  std::size_t mover_count = 0;
  for (std::size_t k = 0; k < n; ++k) {
    mover_flag[k] = (all_move || movable[k] != 0) && samples.weights[k] >= settings.still_below_weight;
    mover_count += mover_flag[k];
  }
  if (mover_count == 0) return 0;

  // The samples that take part: the movers, and the fixed samples within a
  // cell ring of one (their positions never change, so once is enough).
  std::vector<std::uint32_t> active;  // sample ids, ascending
  std::vector<std::uint32_t> movers;  // positions in `active` of the movers
  if (mover_count == n) {
    active.resize(n);
    movers.resize(n);
    for (std::uint32_t k = 0; k < n; ++k) active[k] = movers[k] = k;
  } else {
    std::vector<glm::vec3> moving;
    moving.reserve(mover_count);
    for (std::size_t k = 0; k < n; ++k)
      if (mover_flag[k]) moving.push_back(samples.positions[k]);
    const Bounds b = bounds_of(moving);
    const PointGrid near_movers(moving, clamp_cell_size(cell, b.diagonal() + 2.0f * cell), b.min);
    // A fixed sample takes part where the cube of half a cell around it
    // overlaps a cell holding a mover: where it lies in such a cell grown by
    // half a cell, i.e. in one of the 4 x 4 x 4 half-cells around it. Those
    // half-cells go in a set first, so each sample costs one lookup (eight
    // lookups in the movers' grid per sample of their box, a sixth of the
    // whole spreading of an incremental update, before).
    const float half = 0.5f * near_movers.cell_size(), inv_half = 1.0f / half;
    FlatCellMap near_cells;
    near_cells.reset(64 * near_movers.cell_count());
    for (std::uint32_t c = 0; c < near_movers.cell_count(); ++c) {
      const CellCoord m = near_movers.coord(c);
      for (std::int32_t x = 2 * m.x - 1; x <= 2 * m.x + 2; ++x)
        for (std::int32_t y = 2 * m.y - 1; y <= 2 * m.y + 2; ++y)
          for (std::int32_t z = 2 * m.z - 1; z <= 2 * m.z + 2; ++z) {
            const std::uint64_t key = pack_cell(x, y, z);
            if (near_cells.find(key) == FlatCellMap::kMissing) near_cells.insert(key, 0);
          }
    }
    // Which samples take part, in parallel (1 = fixed and near a mover), then
    // listed in id order.
    std::vector<std::uint8_t> near_flag(n, 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 8192), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t k = r.begin(); k != r.end(); ++k) {
        if (mover_flag[k]) continue;
        const glm::vec3& p = samples.positions[k];
        // Cheap reject first: outside the movers' box grown by a cell.
        if (!glm::all(glm::greaterThanEqual(p, b.min - cell)) || !glm::all(glm::lessThanEqual(p, b.max + cell))) continue;
        const glm::vec3 h = glm::floor((p - b.min) * inv_half);
        near_flag[k] = near_cells.find(pack_cell(static_cast<std::int64_t>(h.x), static_cast<std::int64_t>(h.y),
                                                 static_cast<std::int64_t>(h.z))) != FlatCellMap::kMissing;
      }
    });
    for (std::uint32_t k = 0; k < n; ++k) {
      if (mover_flag[k]) movers.push_back(static_cast<std::uint32_t>(active.size()));
      if (mover_flag[k] || near_flag[k]) active.push_back(k);
    }
  }
  const std::size_t m = active.size();
  // A sample's weight never changes (a move into another weight is
  // refused), so the weights are read, never written.
  std::vector<glm::vec3> pos(m), nrm(m), col(m);
  std::vector<float> wt(m);
  for (std::size_t a = 0; a < m; ++a) {
    const std::uint32_t k = active[a];
    pos[a] = samples.positions[k], nrm[a] = samples.normals[k], col[a] = samples.colours[k], wt[a] = samples.weights[k];
  }
  // Per mover: the input points its fit reads (SurfaceFit::gather) and the
  // point they were gathered around. Whether a list is renewed depends on
  // the mover's own path only, and the list is the same point set either
  // way, so neither threads nor the skin change a result.
  std::vector<std::vector<std::uint32_t>> fit_slots(movers.size());
  std::vector<glm::vec3> fit_anchor(movers.size());
  std::vector<std::uint8_t> fit_gathered(movers.size(), 0);
  NeighbourLists near(movers, m, settings.reach * sigma, kNeighbourSkinRel * sigma);
  std::atomic<std::size_t> moves{0};
  // Per mover: its last move (0 after a step it did not take).
  std::vector<glm::vec3> last_move(movers.size(), glm::vec3(0.0f));
  // The next step's state: the fixed samples' entries are the same in both
  // buffers for good, and every step writes each mover's, moved or not.
  std::vector<glm::vec3> next_pos = pos, next_nrm = nrm, next_col = col;
  for (std::uint32_t it = 0; it < settings.iterations; ++it) {
    near.update(pos, wt);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, movers.size(), 128), [&](const tbb::blocked_range<std::size_t>& r) {
      std::size_t local_moves = 0;
      for (std::size_t t = r.begin(); t != r.end(); ++t) {
        const std::uint32_t a = movers[t];
        const glm::vec3 p = pos[a];
        const float wa = wt[a];
        next_pos[a] = p, next_nrm[a] = nrm[a], next_col[a] = col[a];  // unless it moves
        glm::vec3 offset(0.0f);
        float total = 0.0f;
        // The neighbours in id order: the sums are the same on any thread.
        near.for_each(t, [&](std::uint32_t j) {
          const glm::vec3 dp = p - pos[j];
          const float h = sigma * (wa + wt[j]) * 0.5f;
          float d2 = glm::dot(dp, dp) / (h * h);
          if (d2 >= reach2) return;
          if (settings.inv_sigma_n2 > 0.0f) {
            const glm::vec3 dn = nrm[a] - nrm[j];
            d2 += glm::dot(dn, dn) * settings.inv_sigma_n2;
          }
          if (settings.inv_sigma_c2 > 0.0f) {
            const glm::vec3 dc = col[a] - col[j];
            d2 += glm::dot(dc, dc) * settings.inv_sigma_c2;
          }
          if (d2 >= reach2) return;
          const float phi = std::exp(-settings.sharpness * d2);
          offset += phi * dp;
          total += phi;
        });
        if (!(total > 0.0f)) {
          last_move[t] = glm::vec3(0.0f);
          continue;
        }
        // Heavy-ball momentum: part of the last move, then the same tangent
        // projection and clamp, so a sample still moves at most max_move.
        glm::vec3 move = (settings.step / total) * offset + settings.momentum * last_move[t];
        move -= glm::dot(move, nrm[a]) * nrm[a];  // stay in the tangent plane
        const float h = sigma * wa;
        // At most max_move kernel units a step: a close pair, where the
        // nearest neighbour's offset dominates, would otherwise overshoot.
        const float len2 = glm::dot(move, move), max_move = settings.max_move * h;
        if (len2 > max_move * max_move) move *= max_move / std::sqrt(len2);
        const glm::vec3 q = p + move;
        const float fit_radius = settings.fit_radius * h, skin = kFitSkinRel * h;
        // Renewed a little before the skin is used up (0.99): float rounding
        // must not drop a point on the ball's rim.
        const glm::vec3 from_anchor = q - fit_anchor[t];
        if (!fit_gathered[t] || glm::dot(from_anchor, from_anchor) > 0.98f * skin * skin) {
          surface.gather(q, fit_radius + skin, fit_slots[t]);
          fit_anchor[t] = q, fit_gathered[t] = 1;
        }
        const SurfaceFit::Fit f = surface.project_near(fit_slots[t], q, fit_radius, nrm[a], settings.fit_inv_sigma_n2);
        last_move[t] = glm::vec3(0.0f);
        if (!f.ok || f.nearest_m > kOffSurfaceRel * h) continue;  // off the scan: stay
        // Into a region of another feature weight: stay. The denser side
        // pushes harder across the border, so thin feature strips (brows,
        // eyelids) would leak their samples into the skin.
        if (f.weight != wa) continue;
        next_pos[a] = f.position, next_nrm[a] = f.normal;
        last_move[t] = f.position - p;
        if (surface.has_colours()) next_col[a] = f.colour;
        ++local_moves;
      }
      moves += local_moves;
    });
    std::swap(pos, next_pos), std::swap(nrm, next_nrm), std::swap(col, next_col);
  }
  for (const std::uint32_t a : movers) {
    const std::uint32_t k = active[a];
    samples.positions[k] = pos[a], samples.normals[k] = nrm[a], samples.colours[k] = col[a];
  }
  return moves.load();
}

}  // namespace facestream::resample_detail
