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
//  - Jacobi steps: every sample's move is computed from the previous step's
//    positions and written to its own slot, so the result is the same for
//    any thread count and any partition. Neighbours are found in a grid of
//    the samples rebuilt each step (cells of reach * sigma_p), built only
//    over the samples that move and the fixed ones near them, so an
//    incremental update costs in proportion to its region.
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

SurfaceFit::Fit SurfaceFit::project(const glm::vec3& p, float radius_m, const glm::vec3& normal,
                                    float inv_sigma_n2) const {
  Fit out;
  const float r2 = radius_m * radius_m;
  const float inv_bw2 = 4.0f / r2;  // Gaussian bandwidth radius / 2
  glm::vec3 mean_p(0.0f), mean_n(0.0f), mean_c(0.0f);
  float total = 0.0f, nearest2 = r2;
  std::uint32_t nearest = 0, nearest_slot = 0;
  // Cells in a fixed order, each cell's points in input order: the sums are
  // the same on any thread.
  grid_.for_each_cell_near(p, radius_m, [&](std::uint32_t begin, std::uint32_t end) {
    for (std::uint32_t s = begin; s < end; ++s) {
      const glm::vec3 d = positions_[s] - p;
      const float e = glm::dot(d, d);
      if (e >= r2) continue;
      const glm::vec3 dn = normals_[s] - normal;
      const float w = std::exp(-e * inv_bw2 - glm::dot(dn, dn) * inv_sigma_n2);
      mean_p += w * positions_[s];
      mean_n += w * normals_[s];
      if (has_colours_) mean_c += w * colour_at(s);
      total += w;
      if (e < nearest2 || (e == nearest2 && input_of_[s] < nearest)) nearest2 = e, nearest = input_of_[s], nearest_slot = s;
    }
  });
  if (!(total > 0.0f)) return out;
  const float n_len = glm::length(mean_n);
  if (!(n_len > 1e-6f)) return out;  // opposing normals (a thin sheet): no plane
  mean_p /= total;
  out.normal = mean_n / n_len;
  out.position = p - glm::dot(p - mean_p, out.normal) * out.normal;
  out.colour = mean_c / total;
  out.weight = weights_[nearest_slot];
  out.nearest_m = std::sqrt(nearest2);
  out.ok = true;
  return out;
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
  std::vector<glm::vec3> pos(m), nrm(m), col(m), next_pos, next_nrm, next_col;
  std::vector<float> wt(m), next_wt;
  for (std::size_t a = 0; a < m; ++a) {
    const std::uint32_t k = active[a];
    pos[a] = samples.positions[k], nrm[a] = samples.normals[k], col[a] = samples.colours[k], wt[a] = samples.weights[k];
  }
  std::atomic<std::size_t> moves{0};
  PointGrid grid;
  for (std::uint32_t it = 0; it < settings.iterations; ++it) {
    const Bounds b = bounds_of(pos);
    grid.build(pos, clamp_cell_size(cell, b.diagonal()), b.min);
    next_pos = pos, next_nrm = nrm, next_col = col, next_wt = wt;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, movers.size(), 128), [&](const tbb::blocked_range<std::size_t>& r) {
      std::size_t local_moves = 0;
      for (std::size_t t = r.begin(); t != r.end(); ++t) {
        const std::uint32_t a = movers[t];
        const glm::vec3 p = pos[a];
        const float wa = wt[a];
        glm::vec3 offset(0.0f);
        float total = 0.0f;
        // Cells visited in a fixed order and each cell's samples in id
        // order: the sums are the same on any thread.
        grid.for_each_near(p, settings.reach * sigma * (wa + 1.0f) * 0.5f, [&](std::uint32_t j) {
          if (j == a) return;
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
        if (!(total > 0.0f)) continue;
        glm::vec3 move = (settings.step / total) * offset;
        move -= glm::dot(move, nrm[a]) * nrm[a];  // stay in the tangent plane
        const float h = sigma * wa;
        // At most max_move kernel units a step: a close pair, where the
        // nearest neighbour's offset dominates, would otherwise overshoot.
        const float len2 = glm::dot(move, move), max_move = settings.max_move * h;
        if (len2 > max_move * max_move) move *= max_move / std::sqrt(len2);
        const SurfaceFit::Fit f = surface.project(p + move, settings.fit_radius * h, nrm[a], settings.fit_inv_sigma_n2);
        if (!f.ok || f.nearest_m > kOffSurfaceRel * h) continue;  // off the scan: stay
        // Into a region of another feature weight: stay. The denser side
        // pushes harder across the border, so thin feature strips (brows,
        // eyelids) would leak their samples into the skin.
        if (f.weight != wa) continue;
        next_pos[a] = f.position, next_nrm[a] = f.normal, next_wt[a] = f.weight;
        if (surface.has_colours()) next_col[a] = f.colour;
        ++local_moves;
      }
      moves += local_moves;
    });
    std::swap(pos, next_pos), std::swap(nrm, next_nrm), std::swap(col, next_col), std::swap(wt, next_wt);
  }
  for (const std::uint32_t a : movers) {
    const std::uint32_t k = active[a];
    samples.positions[k] = pos[a], samples.normals[k] = nrm[a], samples.colours[k] = col[a], samples.weights[k] = wt[a];
  }
  return moves.load();
}

}  // namespace facestream::resample_detail
