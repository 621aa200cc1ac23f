// SpectralEngine implementation. See spectral_sampler.cpp for the derivation
// (Öztireli et al. 2010; Kim et al. 2012) and the parallel scheme; this file
// holds the data layout, the local Cholesky solve and the batch driver.
#include "spectral_engine.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <limits>
#include <numeric>
#include <queue>
#include <utility>

#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include "radix_sort.h"

namespace facestream::resample_detail {

namespace {

// Batch sizes of the speculative parallel pass (see spectral_sampler.cpp,
// "Parallelism"). They only change speed, never the result.
constexpr std::size_t kMinBatch = 64;
constexpr std::size_t kMaxBatch = 1 << 15;
// Aim for this fraction of surviving candidates needing a sequential re-solve.
constexpr double kConflictHigh = 0.10;
constexpr double kConflictLow = 0.03;
// Grid cell edge in units of the largest query radius r sigma_p: with 1 every
// query visits the 3x3x3 block around its cell. Half-radius cells (5x5x5
// blocks) test fewer samples per query but visit about three times as many
// cells, and a cell visit (a cache miss on its record and its first slot)
// costs more than the extra distance tests: measured 1.5x slower on the
// 1,004k head, and 2.5x slower to build (125 neighbour lookups per cell).
constexpr float kCellRadii = 1.0f;
// Phase A prefetches the record of the candidate this many places ahead.
constexpr std::size_t kPrefetchAhead = 4;

// exp(x) for x <= 0 in float, branch-free so GCC vectorises the kernel rows
// (SSE2 has no vector exp). Cody-Waite range reduction to |g| <= ln2/2, then
// a degree-6 Taylor polynomial: relative error < 2e-7 for x >= -87, which is
// below the float rounding of the kernel arguments themselves.
inline float exp_neg(float x) {
  // Clamp at -87 on the bit patterns: for x <= 0 (sign bit set) a larger
  // magnitude is a larger unsigned pattern. A float select here is not
  // if-converted (trapping compares), which kept the rows scalar.
  x = std::bit_cast<float>(std::min(std::bit_cast<std::uint32_t>(x), std::bit_cast<std::uint32_t>(-87.0f)));
  const float t = x * 1.44269504088896341f - 0.5f;
  const int n = static_cast<int>(t);  // round(x log2 e) for x <= 0 (truncation towards zero of t)
  const float fn = static_cast<float>(n);
  const float g = (x - fn * 0.693359375f) + fn * 2.12194440e-4f;
  float p = 1.0f + g * (1.0f / 6.0f);
  p = 1.0f + g * (1.0f / 5.0f) * p;
  p = 1.0f + g * (1.0f / 4.0f) * p;
  p = 1.0f + g * (1.0f / 3.0f) * p;
  p = 1.0f + g * (1.0f / 2.0f) * p;
  p = 1.0f + g * p;
  const std::int32_t bits = std::bit_cast<std::int32_t>(p) + static_cast<std::int32_t>(static_cast<std::uint32_t>(n) << 23);
  return std::bit_cast<float>(bits);
}
inline double exp_neg(double x) { return std::exp(x); }

// Cholesky jitter and pivot floor. Accepted samples are at least
// sqrt(-ln(1 - tau) / 2) apart in the scaled space, so K is well conditioned
// and the floor only guards against duplicate points in degenerate input.
template <typename Real>
constexpr Real kJitter = Real(0);
template <>
constexpr float kJitter<float> = 1e-6f;
template <>
constexpr double kJitter<double> = 1e-12;

}  // namespace

/// Scratch of one local solve: the gathered neighbours in scaled coordinates
/// relative to the query (structure of arrays, so kernel rows vectorise) and
/// the incremental Cholesky factor stored transposed (U = L^T row-major), so
/// the forward substitution is a sequence of contiguous axpys.
template <typename Real>
struct LocalSystem {
  /// Lane width of the blocked residual update in delta(); the capacity is
  /// a multiple of it, so a block never runs past a row.
  static constexpr std::size_t kLane = 8;
  explicit LocalSystem(std::size_t cap = 64) { reserve(cap); }
  void reserve(std::size_t cap) {
    if (cap <= capacity) return;
    cap = (cap + kLane - 1) / kLane * kLane;
    capacity = cap;
    coords.assign(9 * cap, Real(0));
    upper.assign(cap * cap, Real(0));
    inv_diag.assign(cap, Real(0));
    z.assign(cap, Real(0));
    row.assign(cap, Real(0));
  }
  std::size_t capacity = 0;
  NeighbourBuffer neighbours;
  std::vector<Real> coords;  ///< 9 x capacity, coordinate-major: coordinate a of neighbour j at a * capacity + j
  std::vector<Real> upper;
  std::vector<Real> inv_diag, z, row;
  Real reject_for = std::numeric_limits<Real>::quiet_NaN();  ///< stop_below that reject_d2 belongs to
  float reject_d2 = -1.0f;
  EngineCounters counters;
};

SpectralEngine::SpectralEngine(const Surfels& cloud, const SpectralSamplerConfig& config, float sigma_p_m,
                               std::span<const std::uint32_t> order, float headroom)
    : config_(config), sigma_p_m_(sigma_p_m) {
  const std::size_t n = cloud.size();
  radius2_ = config.neighbourhood_radius * config.neighbourhood_radius;
  const Bounds b = bounds_of(cloud.positions);
  const glm::vec3 centre = b.center();
  const float inv_n = config.sigma_n > 0.0f && cloud.has_normals() ? 1.0f / config.sigma_n : 0.0f;
  const float inv_c = config.sigma_c_rgb > 0.0f && cloud.has_colors() ? 1.0f / (255.0f * config.sigma_c_rgb) : 0.0f;

  extent_ = glm::length(b.extent());
  grid_sigma_p_m_ = sigma_p_m * std::max(headroom, 1.0f);
  // Cells of kCellRadii times the largest query radius (see kCellRadii).
  cell_size_ = clamp_cell_size(kCellRadii * config_.neighbourhood_radius * grid_sigma_p_m_, extent_);
  max_rings_ = kCellRadii >= 1.0f ? 1 : 2;
  ring_alpha_.assign(max_rings_ + 1, 0.0f);
  for (std::uint32_t k = 1; k <= max_rings_; ++k) {
    const float reach = static_cast<float>(k) * cell_size_;
    ring_alpha_[k] = radius2_ / (reach * reach);
  }
  const float inv_h = 1.0f / cell_size_;
  auto cell_coord = [&](const glm::vec3& p) {
    const glm::vec3 q = (p - centre) * inv_h;
    return CellCoord{static_cast<std::int32_t>(std::floor(q.x)), static_cast<std::int32_t>(std::floor(q.y)),
                     static_cast<std::int32_t>(std::floor(q.z))};
  };
  // Float subtraction and scaling are monotonic, so the lowest cell of any
  // point is the cell of the bounding-box corner.
  const CellCoord lo = cell_coord(b.min);
  const CellCoord hi = cell_coord(b.max);
  const auto span_bits = [](std::int32_t range) { return static_cast<std::uint32_t>(std::bit_width(static_cast<std::uint32_t>(range))); };
  const std::uint32_t bits = std::max({span_bits(hi.x - lo.x), span_bits(hi.y - lo.y), span_bits(hi.z - lo.z), 1u});
  auto spread = [](std::uint64_t v) {
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffull;
    v = (v | v << 16) & 0x1f0000ff0000ffull;
    v = (v | v << 8) & 0x100f00f00f00f00full;
    v = (v | v << 4) & 0x10c30c30c30c30c3ull;
    v = (v | v << 2) & 0x1249249249249249ull;
    return v;
  };
  auto morton = [&](const CellCoord& c) {
    return spread(static_cast<std::uint64_t>(c.x - lo.x)) | spread(static_cast<std::uint64_t>(c.y - lo.y)) << 1 |
           spread(static_cast<std::uint64_t>(c.z - lo.z)) << 2;
  };

  // Local order: points sorted by the Morton (Z-curve) code of their cell,
  // then by rank, so a cell's points are contiguous and in processing order
  // (incremental re-sampling walks them so), and sorting candidates by local
  // id sorts them in space (phase A of the pass reuses the cache lines of
  // overlapping neighbourhoods). Codes are generated in rank order, so a
  // stable sort by code alone gives (code, rank) order: an LSD radix sort,
  // ~30 ms with the codes for 1M points where tbb::parallel_sort of 64-bit
  // (code, rank) keys took ~90 ms on 2 cores. Deterministic (no ties).
  HugeVector<std::uint32_t> by_local(n);  // local id -> rank
  std::iota(by_local.begin(), by_local.end(), 0u);
  // Cells = runs of equal codes, numbered in Morton order.
  cell_begin_.clear();
  cell_coord_.clear();
  const auto sort_into_cells = [&](auto key_zero) {
    using Key = decltype(key_zero);
    HugeVector<Key> code_of(n);  // rank, then (after the sort) local id -> Morton code
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t k = r.begin(); k != r.end(); ++k)
        code_of[k] = static_cast<Key>(morton(cell_coord(cloud.positions[order[k]])));
    });
    radix_sort_by_key(code_of, by_local, 3 * bits);
    for (std::size_t k = 0; k < n; ++k)
      if (k == 0 || code_of[k] != code_of[k - 1]) {
        cell_begin_.push_back(static_cast<std::uint32_t>(k));
        cell_coord_.push_back(cell_coord(cloud.positions[order[by_local[k]]]));
      }
  };
  if (3 * bits <= 32) sort_into_cells(std::uint32_t{0});
  else sort_into_cells(std::uint64_t{0});
  const std::size_t cells = cell_coord_.size();
  cell_begin_.push_back(static_cast<std::uint32_t>(n));
  cell_map_.reset(cells);
  for (std::uint32_t c = 0; c < cells; ++c) cell_map_.insert(pack_cell(cell_coord_[c].x, cell_coord_[c].y, cell_coord_[c].z), c);

  // Kernel layout in local order, written once. The input is read in order
  // and the 48-byte records are scattered (stores do not stall like the
  // random reads of the other direction).
  points_.resize(n);
  weights_.resize(n);
  input_of_.resize(n);
  local_of_.resize(n);
  local_order_.resize(n);
  for (std::uint32_t k = 0; k < n; ++k) {
    const std::uint32_t rank = by_local[k];
    local_order_[rank] = k;
    local_of_[order[rank]] = k;
  }
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 8192), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const std::uint32_t k = local_of_[i];
      KernelPoint& kp = points_[k];
      const glm::vec3 p = cloud.positions[i] - centre;
      kp.p[0] = p.x, kp.p[1] = p.y, kp.p[2] = p.z;
      const glm::vec3 nn = cloud.has_normals() ? cloud.normals[i] * inv_n : glm::vec3(0.0f);
      kp.n[0] = nn.x, kp.n[1] = nn.y, kp.n[2] = nn.z;
      const glm::vec3 col = cloud.has_colors() ? glm::vec3(cloud.colors[i]) * inv_c : glm::vec3(0.0f);
      kp.c[0] = col.x, kp.c[1] = col.y, kp.c[2] = col.z;
      kp.alpha = 0.0f;
      kp.rank = by_local[k];
      weights_[k] = weight_at(cloud, i);
      input_of_[k] = static_cast<std::uint32_t>(i);
    }
  });
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 256), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t c = r.begin(); c != r.end(); ++c)
      for (std::uint32_t k = cell_begin_[c]; k < cell_begin_[c + 1]; ++k) points_[k].cell = static_cast<std::uint32_t>(c);
  });
  build_grid();
  rescale(sigma_p_m);
}

SpectralEngine::~SpectralEngine() = default;

void SpectralEngine::build_grid() {
  const std::size_t n = points_.size();
  const std::size_t cells = cell_coord_.size();
  // Neighbour cells of every cell up to max_rings_, sorted by ring.
  const std::uint32_t stride = max_rings_ + 1;
  nbr_begin_.assign(cells + 1, 0);
  nbr_ring_end_.assign(cells * stride, 0);
  // Stencil offsets sorted by ring (Chebyshev distance), so each list comes
  // out ring by ring without a sort.
  struct Offset {
    int dx, dy, dz;
    std::uint32_t ring;
  };
  std::vector<Offset> offsets;
  {
    const int e = static_cast<int>(max_rings_);
    for (int dx = -e; dx <= e; ++dx)
      for (int dy = -e; dy <= e; ++dy)
        for (int dz = -e; dz <= e; ++dz)
          offsets.push_back({dx, dy, dz, static_cast<std::uint32_t>(std::max({std::abs(dx), std::abs(dy), std::abs(dz)}))});
    std::stable_sort(offsets.begin(), offsets.end(), [](const Offset& a, const Offset& b) { return a.ring < b.ring; });
  }
  std::vector<std::vector<NeighbourCell>> lists(cells);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 256), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<NeighbourCell> found;
    for (std::size_t c = r.begin(); c != r.end(); ++c) {
      const CellCoord cc = cell_coord_[c];
      found.clear();
      std::uint32_t ring = 0;
      for (const Offset& o : offsets) {
        while (ring < o.ring) nbr_ring_end_[c * stride + ring++] = static_cast<std::uint32_t>(found.size());
        const std::uint32_t id = cell_map_.find(pack_cell(cc.x + o.dx, cc.y + o.dy, cc.z + o.dz));
        if (id != FlatCellMap::kMissing)
          found.push_back({id, {static_cast<std::int8_t>(o.dx), static_cast<std::int8_t>(o.dy), static_cast<std::int8_t>(o.dz)}});
      }
      while (ring <= max_rings_) nbr_ring_end_[c * stride + ring++] = static_cast<std::uint32_t>(found.size());
      lists[c].assign(found.begin(), found.end());  // ring ends relative for now
    }
  });
  for (std::size_t c = 0; c < cells; ++c) nbr_begin_[c + 1] = nbr_begin_[c] + static_cast<std::uint32_t>(lists[c].size());
  nbr_cells_.resize(nbr_begin_[cells]);
  for (std::size_t c = 0; c < cells; ++c) {
    std::copy(lists[c].begin(), lists[c].end(), nbr_cells_.begin() + nbr_begin_[c]);
    for (std::uint32_t ring = 0; ring <= max_rings_; ++ring) nbr_ring_end_[c * stride + ring] += nbr_begin_[c];
  }

  cells_.resize(cells);
  for (std::size_t c = 0; c < cells; ++c) {
    const CellCoord cc = cell_coord_[c];
    cells_[c] = {{static_cast<float>(cc.x) * cell_size_, static_cast<float>(cc.y) * cell_size_,
                  static_cast<float>(cc.z) * cell_size_},
                 cell_begin_[c], 0, 0};
  }
  batch_first_.assign(cells, 0);
  dilated_ = StampSet(cells);
  slot_positions_.assign(n, SamplePosition{});
  slot_attributes_.assign(n, SampleAttributes{});
  is_sample_.assign(n, 0);
  delta_.assign(n, 0.0f);
  sample_count_ = 0;
}

bool SpectralEngine::rescale(float sigma_p_m) {
  if (sigma_p_m > grid_sigma_p_m_) return false;
  sigma_p_m_ = sigma_p_m;
  const std::size_t n = points_.size();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const float s = sigma_p_m_ * weights_[i];
      points_[i].alpha = 1.0f / (s * s);
    }
  });
  clear_samples();
  return true;
}

void SpectralEngine::clear_samples() {
  for (CellInfo& c : cells_) c.count = 0;
  std::fill(is_sample_.begin(), is_sample_.end(), std::uint8_t{0});
  sample_count_ = 0;
}

void SpectralEngine::set_weight(std::uint32_t local, float w) {
  weights_[local] = w;
  const float s = sigma_p_m_ * w;
  points_[local].alpha = 1.0f / (s * s);
}

std::uint32_t SpectralEngine::rings_for(float alpha) const {
  // The query radius r / sqrt(alpha) = r sigma_p w fits in `k` rings of cells
  // when alpha >= (r / (k h))^2; thresholds precomputed (no sqrt per query).
  std::uint32_t rings = 1;
  while (rings < max_rings_ && alpha < ring_alpha_[rings]) ++rings;
  return rings;
}

namespace {

/// Orders n neighbours by (d2, rank) ascending. Keys are unique (ranks are)
/// and d2 >= 0, so its bit pattern orders like the float. Up to 16 entries,
/// each one's place is the count of smaller keys over a fixed 8- or 16-wide
/// row: no data-dependent branch (an insertion sort mispredicted about once
/// per entry, and most lists are this short).
void sort_nearest_first(Neighbour* v, std::size_t n) {
  const auto key = [](const Neighbour& e) {
    return (static_cast<std::uint64_t>(std::bit_cast<std::uint32_t>(e.d2)) << 32) | e.rank;
  };
  if (n > 16) {
    std::sort(v, v + n, [&](const Neighbour& a, const Neighbour& b) { return key(a) < key(b); });
    return;
  }
  // Row width 8 or 16: the fixed-length inner loop unrolls, padding keys
  // (all ones) are never smaller.
  const auto place_all = [&]<std::size_t kWidth>() {
    std::uint64_t keys[kWidth];
    Neighbour sorted[kWidth];
    for (std::size_t i = 0; i < kWidth; ++i) keys[i] = i < n ? key(v[i]) : ~std::uint64_t{0};
    for (std::size_t i = 0; i < n; ++i) {
      std::size_t place = 0;
      for (std::size_t j = 0; j < kWidth; ++j) place += keys[j] < keys[i];
      sorted[place] = v[i];
    }
    std::copy(sorted, sorted + n, v);
  };
  if (n <= 8) place_all.template operator()<8>();
  else place_all.template operator()<16>();
}

}  // namespace

/// dp2 (the positional term, already scaled) plus the normal and colour
/// terms of the squared kernel distance between a sample and query qp, summed
/// in that order. The gather and the conflict test must agree to the bit.
inline float add_attribute_d2(float dp2, const SampleAttributes& sa, const KernelPoint& qp) {
  const float nx = sa.n[0] - qp.n[0], ny = sa.n[1] - qp.n[1], nz = sa.n[2] - qp.n[2];
  const float cr = sa.c[0] - qp.c[0], cg = sa.c[1] - qp.c[1], cb = sa.c[2] - qp.c[2];
  return dp2 + nx * nx + ny * ny + nz * nz + cr * cr + cg * cg + cb * cb;
}

/// A query's positional ball against the boxes of its cell's neighbours.
/// The box of the neighbour at offset d follows from q's position inside its
/// own cell (the first list entry), so no neighbour record is loaded for a
/// cell the ball cannot reach.
struct SpectralEngine::BallAgainstCells {
  static constexpr int kMaxOffset = 2;  ///< offsets of the neighbour lists are within +-max_rings_ <= 2

  BallAgainstCells(const SpectralEngine& e, const KernelPoint& qp, float radius_m2)
      // Skips only boxes clearly outside the ball: u carries the rounding of
      // two coordinates, so the margin keeps the test conservative.
      : skip_m2(radius_m2 * (1.0f + 1e-4f)) {
    const float h = e.cell_size_;
    // Per axis, the gap from q to the slab at offset d is d h - u above
    // (d > 0), u + (-d - 1) h below (d < 0) and 0 for d = 0, u being q's
    // coordinate inside its own cell. The squared gaps of the few offsets
    // are tabulated once per query, so a box test is three loads and two
    // adds (computing them per neighbour was a fifth of the gather's
    // instructions). u outside [0, h) by rounding only makes a gap of
    // -epsilon, whose square is negligible.
    for (int a = 0; a < 3; ++a) {
      const float u = qp.p[a] - e.cells_[qp.cell].lo[a];
      for (int d = -kMaxOffset; d <= kMaxOffset; ++d) {
        const float v = d > 0 ? static_cast<float>(d) * h - u : d < 0 ? u + static_cast<float>(-d - 1) * h : 0.0f;
        gap2[a][d + kMaxOffset] = v * v;
      }
    }
  }
  /// Squared distance (metres^2) from the query to the box of `nb`.
  float box_m2(const NeighbourCell& nb) const {
    return gap2[0][nb.offset[0] + kMaxOffset] + gap2[1][nb.offset[1] + kMaxOffset] + gap2[2][nb.offset[2] + kMaxOffset];
  }
  bool misses(const NeighbourCell& nb) const { return box_m2(nb) >= skip_m2; }
  float gap2[3][2 * kMaxOffset + 1];  ///< squared gap per axis and offset (metres^2)
  float skip_m2;
};

float SpectralEngine::gather(std::uint32_t q, Visibility visibility, NeighbourBuffer& out,
                            float reject_d2) const {
  out.clear();
  const KernelPoint& qp = points_[q];
  const float alpha = qp.alpha;
  const float radius_m2 = radius2_ / alpha;  // (r sigma_p w)^2, metres^2
  const std::uint32_t c = qp.cell;
  const std::uint32_t end = nbr_ring_end_[c * (max_rings_ + 1) + rings_for(alpha)];
  const BallAgainstCells ball(*this, qp, radius_m2);
  const bool earlier_only = visibility == Visibility::kEarlierRank;
  // Locals: the sweeps write through a Neighbour*, which could alias members.
  const float qx = qp.p[0], qy = qp.p[1], qz = qp.p[2];
  const std::uint32_t q_rank = qp.rank;
  const float r2 = radius2_;
  // Per cell, a branch-free positional sweep over every sample (the test
  // fails for most of them, and unpredictable branches were most of the
  // gather's time) appends the passing ones; a second sweep then reads only
  // their normals and colours and keeps those inside the full kernel ball.
  // The own cell (the first list entry) is finished first, since it settles
  // most hard rejections; the other cells' second sweeps are one loop (a
  // loop exit per visited cell was a sixth of the gather's mispredictions).
  std::size_t n = 0;
  const auto sweep_positions = [&](const CellInfo& cell) {
    const SamplePosition* pos = slot_positions_.data() + cell.begin;
    const std::uint32_t count = cell.count;
    Neighbour* o = out.reserve_tail(count);
    for (std::uint32_t s = 0; s < count; ++s) {
      const SamplePosition& sp = pos[s];
      const float dx = sp.p[0] - qx, dy = sp.p[1] - qy, dz = sp.p[2] - qz;
      const float dp2 = alpha * (dx * dx + dy * dy + dz * dz);
      // sp.rank == q_rank: q itself.
      const bool visible = earlier_only ? sp.rank < q_rank : sp.rank != q_rank;
      o[n] = {dp2, sp.rank, cell.begin + s};
      n += static_cast<std::size_t>(visible & (dp2 < r2));
    }
    out.set_size(n);
  };
  // Completes [kept, n) to full kernel distances, keeping those inside the
  // ball; returns a hit within the hard-rejection radius, or -1.
  std::size_t kept = 0;
  const auto sweep_attributes = [&]() {
    Neighbour* o = out.data();
    for (std::size_t t = kept; t < n; ++t) {
      const Neighbour e = o[t];
      const float d2 = add_attribute_d2(e.d2, slot_attributes_[e.slot], qp);
      if (d2 >= r2) continue;
      if (d2 <= reject_d2) return d2;
      o[kept++] = {d2, e.rank, e.slot};
    }
    n = kept;
    out.set_size(kept);
    return -1.0f;
  };
  const std::uint32_t own = nbr_begin_[c];  // offset (0, 0, 0): inside the ball
  sweep_positions(cells_[nbr_cells_[own].cell]);
  if (const float hit = sweep_attributes(); hit >= 0.0f) return hit;
  for (std::uint32_t k = own + 1; k < end; ++k) {
    const NeighbourCell nb = nbr_cells_[k];
    if (!ball.misses(nb)) sweep_positions(cells_[nb.cell]);
  }
  if (const float hit = sweep_attributes(); hit >= 0.0f) return hit;
  // Nearest first (ties by rank), so the early exit below sees the largest
  // kernel values first and the order never depends on the grid layout.
  sort_nearest_first(out.data(), out.size());
  if (config_.max_neighbours > 0 && out.size() > config_.max_neighbours) out.set_size(config_.max_neighbours);
  return -1.0f;
}

template <typename Real>
Real SpectralEngine::delta(std::uint32_t q, Real stop_below, Visibility visibility, LocalSystem<Real>& s) const {
  // A3b: Delta_S(x) <= 1 - k(x, s)^2 for every sample s, so a sample closer
  // than sqrt(-ln(1 - stop) / 2) settles the rejection before the solve (and
  // usually before the rest of the neighbourhood is even scanned; the own
  // cell comes first). The incremental solve would reach the same verdict at
  // its first neighbour.
  if (stop_below != s.reject_for) {  // one log per pass, not per query
    s.reject_for = stop_below;
    s.reject_d2 = stop_below > Real(0) && stop_below < Real(1)
                      ? static_cast<float>(-std::log(1.0 - static_cast<double>(stop_below)) / 2.0)
                      : -1.0f;
  }
  const float reject_d2 = s.reject_d2;
  const float hit = gather(q, visibility, s.neighbours, reject_d2);
  ++s.counters.evaluations;
  if (hit >= 0.0f) ++s.counters.hard_rejections;
  else s.counters.gathered += s.neighbours.size();
  if (hit >= 0.0f) return std::min(stop_below, Real(1) - exp_neg(Real(-2) * static_cast<Real>(hit)));
  const std::size_t m = s.neighbours.size();
  if (m == 0) return Real(1);
  s.reserve(std::max<std::size_t>(m, 16));
  const std::size_t cap = s.capacity;
  const KernelPoint& qp = points_[q];
  const Real sa = std::sqrt(static_cast<Real>(qp.alpha));
  for (std::size_t j = 0; j < m; ++j) {
    const SamplePosition& sp = slot_positions_[s.neighbours[j].slot];
    const SampleAttributes& st = slot_attributes_[s.neighbours[j].slot];
    for (int a = 0; a < 3; ++a) {
      s.coords[a * cap + j] = (static_cast<Real>(sp.p[a]) - static_cast<Real>(qp.p[a])) * sa;
      s.coords[(3 + a) * cap + j] = static_cast<Real>(st.n[a]) - static_cast<Real>(qp.n[a]);
      s.coords[(6 + a) * cap + j] = static_cast<Real>(st.c[a]) - static_cast<Real>(qp.c[a]);
    }
  }
  Real d = Real(1);
  Real* const row = s.row.data();
  for (std::size_t j = 0; j < m; ++j) {
    // Kernel row k(x_i, x_j), i < j, at the query's scale (section 2.4 fix).
    Real qq = 0;
    for (int a = 0; a < 9; ++a) qq += s.coords[a * cap + j] * s.coords[a * cap + j];
    const Real kq = exp_neg(-qq);
    // One fused loop over i (was one loop per coordinate, then one for the
    // exponentials): rows are short (a few to tens of entries), so loop
    // overhead dominated. Same summation order, same results.
    // __restrict and the written-out sum below let GCC vectorise over i.
    const Real* __restrict y = s.coords.data();
    Real* __restrict out_row = row;
    Real yj[9];
    for (int a = 0; a < 9; ++a) yj[a] = y[a * cap + j];
    const Real *y0 = y, *y1 = y + cap, *y2 = y + 2 * cap, *y3 = y + 3 * cap, *y4 = y + 4 * cap, *y5 = y + 5 * cap,
               *y6 = y + 6 * cap, *y7 = y + 7 * cap, *y8 = y + 8 * cap;
    for (std::size_t i = 0; i < j; ++i) {
      // Written out: the vectoriser does not see through an inner loop here.
      const Real t0 = y0[i] - yj[0], t1 = y1[i] - yj[1], t2 = y2[i] - yj[2], t3 = y3[i] - yj[3], t4 = y4[i] - yj[4],
                 t5 = y5[i] - yj[5], t6 = y6[i] - yj[6], t7 = y7[i] - yj[7], t8 = y8[i] - yj[8];
      const Real r = ((((((((Real(0) + t0 * t0) + t1 * t1) + t2 * t2) + t3 * t3) + t4 * t4) + t5 * t5) + t6 * t6) + t7 * t7) +
                     t8 * t8;
      out_row[i] = exp_neg(-r);
    }
    // Forward substitution L l = row, column-oriented on U = L^T: after step
    // i, row[t] for t > i holds the residual. l_i goes to U[i][j].
    // The update of the residual runs over whole blocks of kLane entries
    // (from the block holding i + 1 to the one holding j - 1): the entries
    // it touches outside (i, j) are ones no later step reads before
    // rewriting them (row[t <= i] is consumed; row[t >= j] is written afresh
    // by the kernel row of a later column), and fixed-length
    // blocks vectorise without the short, varying tails whose loop exits
    // were a fifth of all mispredicted branches.
    Real ss = 0, zz = kq;
    constexpr std::size_t kLane = LocalSystem<Real>::kLane;
    const std::size_t t_end = (j + kLane - 1) / kLane * kLane;  // <= cap, a multiple of kLane
    for (std::size_t i = 0; i < j; ++i) {
      Real* ui = s.upper.data() + i * cap;
      const Real li = row[i] * s.inv_diag[i];
      ui[j] = li;
      ss += li * li;
      zz -= li * s.z[i];
      for (std::size_t t0 = (i + 1) / kLane * kLane; t0 < t_end; t0 += kLane)
        for (std::size_t t = t0; t < t0 + kLane; ++t) row[t] -= ui[t] * li;
    }
    Real pivot = Real(1) + kJitter<Real> - ss;
    if (pivot < kJitter<Real> + std::numeric_limits<Real>::min()) pivot = kJitter<Real> + std::numeric_limits<Real>::min();
    s.inv_diag[j] = Real(1) / std::sqrt(pivot);  // U's diagonal is never read back: only its inverse
    s.z[j] = zz * s.inv_diag[j];
    d -= s.z[j] * s.z[j];
    ++s.counters.solved_rows;
    // Delta never grows as samples are added (design note 3c), so once it is
    // at or below the threshold the candidate is rejected whatever follows.
    if (d <= stop_below) return d;
  }
  return d;
}

bool SpectralEngine::in_conflict_ball(const KernelPoint& qp, const float (&p)[3], const SampleAttributes& a) const {
  const float limit = conflict_limit();
  const float dx = p[0] - qp.p[0], dy = p[1] - qp.p[1], dz = p[2] - qp.p[2];
  const float dp2 = qp.alpha * (dx * dx + dy * dy + dz * dz);
  return dp2 < limit && add_attribute_d2(dp2, a, qp) < limit;
}

bool SpectralEngine::touched_in_batch(std::uint32_t q, bool earlier_rank_only) const {
  // Exact, not per cell: a sample accepted in this batch changes q's Delta
  // only if q's gather would collect it, i.e. it lies inside q's kernel ball.
  // Testing cells instead flagged every survivor near any new sample, and in
  // w = 0.5 regions (query balls half a cell wide, 4x the sample density) the
  // conflict rate then kept the batches at ~80 candidates.
  const KernelPoint& qp = points_[q];
  const float alpha = qp.alpha;
  const BallAgainstCells ball(*this, qp, conflict_limit() / alpha);
  const std::uint32_t c = qp.cell;
  const std::uint32_t end = nbr_ring_end_[c * (max_rings_ + 1) + rings_for(alpha)];
  for (std::uint32_t k = nbr_begin_[c]; k < end; ++k) {
    // The stamp first: most neighbour cells received nothing in this batch.
    const std::uint32_t nc = nbr_cells_[k].cell;
    const CellInfo& cell = cells_[nc];
    if (cell.stamp != batch_stamp_ || ball.misses(nbr_cells_[k])) continue;
    // This batch's samples are the tail of the cell's slots: insert_sample
    // appends, and the only removal during a pass (a rejected survivor of
    // this batch) fills its slot with the last one, also of this batch.
    for (std::uint32_t slot = cell.begin + batch_first_[nc]; slot < cell.begin + cell.count; ++slot) {
      const SamplePosition& sp = slot_positions_[slot];
      if (earlier_rank_only && sp.rank >= qp.rank) continue;
      if (in_conflict_ball(qp, sp.p, slot_attributes_[slot])) return true;
    }
  }
  return false;
}

bool SpectralEngine::near_any(std::uint32_t q, std::span<const std::uint32_t> locals) const {
  // Against the points' own records: the slots held copies of exactly
  // these values.
  const KernelPoint& qp = points_[q];
  for (const std::uint32_t local : locals) {
    const KernelPoint& kp = points_[local];
    const SampleAttributes attributes{{kp.n[0], kp.n[1], kp.n[2]}, {kp.c[0], kp.c[1], kp.c[2]}};
    if (in_conflict_ball(qp, kp.p, attributes)) return true;
  }
  return false;
}

void SpectralEngine::insert_sample(std::uint32_t local, float delta) {
  place_sample(local, delta);
  ++sample_count_;
}

void SpectralEngine::place_sample(std::uint32_t local, float delta) {
  const KernelPoint& kp = points_[local];
  CellInfo& cell = cells_[kp.cell];
  if (cell.stamp != batch_stamp_) {
    cell.stamp = batch_stamp_;
    batch_first_[kp.cell] = cell.count;
  }
  const std::uint32_t slot = cell.begin + cell.count++;
  SamplePosition& sp = slot_positions_[slot];
  SampleAttributes& sa = slot_attributes_[slot];
  for (int a = 0; a < 3; ++a) sp.p[a] = kp.p[a], sa.n[a] = kp.n[a], sa.c[a] = kp.c[a];
  sp.rank = kp.rank;
  is_sample_[local] = 1;
  delta_[local] = delta;
}

void SpectralEngine::remove_sample(std::uint32_t local) {
  if (!is_sample_[local]) return;
  const KernelPoint& kp = points_[local];
  CellInfo& cell = cells_[kp.cell];
  const std::uint32_t last = cell.begin + cell.count - 1;
  for (std::uint32_t slot = cell.begin; slot <= last; ++slot)
    if (slot_positions_[slot].rank == kp.rank) {
      slot_positions_[slot] = slot_positions_[last];
      slot_attributes_[slot] = slot_attributes_[last];
      --cell.count;
      break;
    }
  is_sample_[local] = 0;
  --sample_count_;
}

std::size_t SpectralEngine::clear_cell(std::uint32_t cell) {
  std::size_t removed = 0;
  for (std::uint32_t local = cell_begin_[cell]; local < cell_begin_[cell + 1]; ++local) {
    removed += is_sample_[local];
    is_sample_[local] = 0;
  }
  cells_[cell].count = 0;
  sample_count_ -= removed;
  return removed;
}

std::size_t SpectralEngine::threshold_pass(std::span<const std::uint32_t> candidates, float tau,
                                           Visibility visibility, std::size_t stop_at_count,
                                           const ProgressFn& progress, std::string_view phase, double p0,
                                           double p1) {
  if (config_.arithmetic == SpectralArithmetic::kDouble)
    return threshold_pass_impl<double>(candidates, tau, visibility, stop_at_count, progress, phase, p0, p1);
  return threshold_pass_impl<float>(candidates, tau, visibility, stop_at_count, progress, phase, p0, p1);
}

template <typename Real>
std::size_t SpectralEngine::threshold_pass_impl(std::span<const std::uint32_t> candidates, float tau_f,
                                                Visibility visibility, std::size_t stop_at_count,
                                                const ProgressFn& progress, std::string_view phase, double p0,
                                                double p1) {
  const Real tau = static_cast<Real>(tau_f);
  const std::size_t cap = std::max<std::size_t>(config_.max_neighbours, 16);
  tbb::enumerable_thread_specific<LocalSystem<Real>> systems([cap] { return LocalSystem<Real>(cap); });
  LocalSystem<Real> sequential(cap);
  // Per batch, indexed by the Morton-order position k (so each thread writes
  // one contiguous range: scattering to processing-order places put
  // neighbouring entries on different cores, and the shared cache lines
  // bounced between them).
  std::vector<Real> value(kMaxBatch);
  std::vector<std::uint8_t> survives(kMaxBatch), flagged(kMaxBatch);
  std::vector<std::uint64_t> settle;    // (place in the batch, k) of the flagged survivors
  std::vector<std::uint32_t> rejected;  // survivors rejected in phase B of the current batch
  // Phase A's evaluation order: local ids (Morton order, for cache reuse)
  // with each one's place in the batch.
  std::vector<std::uint32_t> spatial_ids, spatial_slots;
  std::vector<std::uint32_t> k_of_place;  // inverse of spatial_slots (sequential phase B)
  const auto id_bits = static_cast<std::uint32_t>(std::bit_width(points_.size()));
  const std::size_t before = sample_count_;
  std::size_t batch = kMinBatch;
  std::size_t pos = 0;
  while (pos < candidates.size() && sample_count_ < stop_at_count) {
    const std::size_t end = std::min(candidates.size(), pos + batch);
    const std::size_t size = end - pos;
    ++batch_stamp_;
    // Phase A (parallel, read-only): Delta of every candidate against the
    // samples accepted before this batch. Rejections here are final, because
    // samples accepted later in the batch can only lower Delta.
    // Evaluated in local-id (Morton) order for cache reuse; the order of
    // independent evaluations cannot change their results.
    spatial_ids.assign(candidates.begin() + static_cast<std::ptrdiff_t>(pos),
                       candidates.begin() + static_cast<std::ptrdiff_t>(end));
    spatial_slots.resize(size);
    std::iota(spatial_slots.begin(), spatial_slots.end(), 0u);
    radix_sort_by_key(spatial_ids, spatial_slots, id_bits);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, size, 8), [&](const tbb::blocked_range<std::size_t>& r) {
      LocalSystem<Real>& system = systems.local();
      for (std::size_t k = r.begin(); k != r.end(); ++k) {
        // The candidates of a batch are sparse in the point array (one in
        // tens), so the hardware prefetcher misses their records; ask early.
        if (k + kPrefetchAhead < r.end()) {
          const KernelPoint& ahead = points_[spatial_ids[k + kPrefetchAhead]];
          __builtin_prefetch(&ahead);
          __builtin_prefetch(&nbr_begin_[ahead.cell]);
        }
        const Real d = delta<Real>(spatial_ids[k], tau, visibility, system);
        value[k] = d;
        survives[k] = d > tau;
      }
    });
    std::size_t survivors = 0, conflicts = 0;
    if (visibility == Visibility::kEarlierRank && stop_at_count - sample_count_ >= size) {
      // Phase B of the threshold pass proper, mostly parallel. A survivor
      // with no earlier survivor of this batch inside its kernel ball saw
      // exactly the sample set the sequential pass shows it: accepted.
      // Every survivor is inserted first (cell by cell, in parallel: the
      // slot order never changes a result, as neighbours are sorted by
      // distance and rank), so the others ("flagged") are re-solved in
      // parallel against all earlier survivors. That re-solve is exact
      // unless an earlier survivor inside the ball is itself rejected in the
      // end; the flagged ones are therefore settled in processing order,
      // each re-solved once more, sequentially, only if a survivor rejected
      // so far in this batch lies inside its ball (they are removed as they
      // are rejected, so the state it then sees is the sequential one).
      // Queries see only earlier ranks, so the later survivors inserted
      // early are invisible to them.
      // Insertion: a chunk takes the cells whose first candidate of the
      // batch lies in it (spatial_ids ascend, so a cell's candidates are
      // consecutive). Done serially on two cores, the insertions took 2.5
      // times their single-core time, as the slots they write had just been
      // read by the other core.
      std::atomic<std::size_t> inserted{0};
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, size, 32), [&](const tbb::blocked_range<std::size_t>& r) {
        const auto cell_starts_at = [&](std::size_t k) {
          return k == 0 || k >= size || points_[spatial_ids[k]].cell != points_[spatial_ids[k - 1]].cell;
        };
        std::size_t k = r.begin(), stop = r.end();
        while (k < stop && !cell_starts_at(k)) ++k;
        if (k == stop) return;  // no cell starts here: its entries belong to an earlier chunk's cell
        while (!cell_starts_at(stop)) ++stop;
        std::size_t count = 0;
        for (; k < stop; ++k)
          if (survives[k]) {
            ++count;
            place_sample(spatial_ids[k], static_cast<float>(value[k]));
          }
        inserted.fetch_add(count, std::memory_order_relaxed);
      });
      survivors = inserted.load();
      sample_count_ += survivors;
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, size, 8), [&](const tbb::blocked_range<std::size_t>& r) {
        LocalSystem<Real>& system = systems.local();
        for (std::size_t k = r.begin(); k != r.end(); ++k) {
          const bool flag = survives[k] && touched_in_batch(spatial_ids[k], /*earlier_rank_only=*/true);
          flagged[k] = flag;
          if (flag) value[k] = delta<Real>(spatial_ids[k], tau, visibility, system);
        }
      });
      settle.clear();
      for (std::size_t k = 0; k < size; ++k)
        if (flagged[k]) settle.push_back(static_cast<std::uint64_t>(spatial_slots[k]) << 32 | k);
      std::sort(settle.begin(), settle.end());  // processing order
      rejected.clear();
      for (const std::uint64_t entry : settle) {
        const auto k = static_cast<std::uint32_t>(entry);
        const std::uint32_t q = spatial_ids[k];
        Real d = value[k];
        if (!rejected.empty() && near_any(q, rejected)) {
          ++counters_.resolves;
          d = delta<Real>(q, tau, visibility, sequential);
        }
        if (d > tau) {
          delta_[q] = static_cast<float>(d);
        } else {
          remove_sample(q);
          rejected.push_back(q);
        }
      }
      conflicts = settle.size();
      counters_.resolves += conflicts;
    } else {
      // Phase B, sequential in processing order (passes that see every
      // sample, or stop at a count): a survivor with no sample accepted
      // earlier in this batch near it saw exactly the sample set the
      // sequential algorithm would show it; otherwise it is re-solved now.
      k_of_place.resize(size);
      for (std::uint32_t k = 0; k < size; ++k) k_of_place[spatial_slots[k]] = k;
      for (std::size_t place = 0; place < size && sample_count_ < stop_at_count; ++place) {
        const std::uint32_t k = k_of_place[place];
        if (!survives[k]) continue;
        ++survivors;
        const std::uint32_t q = spatial_ids[k];
        Real d = value[k];
        if (touched_in_batch(q, /*earlier_rank_only=*/false)) {
          ++conflicts;
          ++counters_.resolves;
          d = delta<Real>(q, tau, visibility, sequential);
        }
        if (d > tau) insert_sample(q, static_cast<float>(d));
      }
    }
    if (survivors > 0) {
      const double rate = static_cast<double>(conflicts) / static_cast<double>(survivors);
      if (rate > kConflictHigh) batch = std::max(kMinBatch, batch / 2);
      else if (rate < kConflictLow) batch = std::min(kMaxBatch, batch * 2);
    } else {
      batch = std::min(kMaxBatch, batch * 2);
    }
    pos = end;
    report(progress, p0 + (p1 - p0) * static_cast<double>(pos) / static_cast<double>(candidates.size()), phase);
  }
  for (const LocalSystem<Real>& system : systems) counters_ += system.counters;
  counters_ += sequential.counters;
  return sample_count_ - before;
}

std::size_t SpectralEngine::trim_to(std::size_t count) {
  if (config_.arithmetic == SpectralArithmetic::kDouble) return trim_impl<double>(count);
  return trim_impl<float>(count);
}

template <typename Real>
std::size_t SpectralEngine::trim_impl(std::size_t count) {
  if (sample_count_ <= count) return 0;
  std::vector<std::uint32_t> samples;
  samples.reserve(sample_count_);
  for (std::uint32_t i = 0; i < points_.size(); ++i)
    if (is_sample_[i]) samples.push_back(i);
  const std::size_t cap = std::max<std::size_t>(config_.max_neighbours, 16);
  tbb::enumerable_thread_specific<LocalSystem<Real>> systems([cap] { return LocalSystem<Real>(cap); });
  std::vector<Real> loo(samples.size());
  // Leave-one-out Delta of every sample (design note 3d): how much of the
  // kernel spectrum it alone carries. Removing the smallest loses the least.
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, samples.size()), [&](const tbb::blocked_range<std::size_t>& r) {
    LocalSystem<Real>& system = systems.local();
    for (std::size_t k = r.begin(); k != r.end(); ++k)
      loo[k] = delta<Real>(samples[k], Real(-1), Visibility::kAllButSelf, system);
  });
  struct Entry {
    Real value;
    std::uint32_t rank;
    std::uint32_t id;
    bool operator>(const Entry& o) const { return value > o.value || (value == o.value && rank > o.rank); }
  };
  std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> heap;
  for (std::size_t k = 0; k < samples.size(); ++k) heap.push({loo[k], points_[samples[k]].rank, samples[k]});
  LocalSystem<Real> sequential(cap);
  std::size_t removed = 0;
  // Lazy greedy: removals only raise the others' leave-one-out Delta, so a
  // stale key is a lower bound and a recomputed minimum that still beats the
  // next key is the true minimum.
  while (sample_count_ > count && !heap.empty()) {
    const Entry top = heap.top();
    heap.pop();
    if (!is_sample_[top.id]) continue;
    const Real v = delta<Real>(top.id, Real(-1), Visibility::kAllButSelf, sequential);
    const Entry fresh{v, top.rank, top.id};
    if (heap.empty() || !(fresh > heap.top())) {
      remove_sample(top.id);
      ++removed;
    } else {
      heap.push(fresh);
    }
  }
  for (const LocalSystem<Real>& system : systems) counters_ += system.counters;
  counters_ += sequential.counters;
  return removed;
}

std::size_t SpectralEngine::greedy_select(std::span<const std::uint32_t> candidates, std::size_t stop_at_count,
                                          float stop_at_delta) {
  if (config_.arithmetic == SpectralArithmetic::kDouble)
    return greedy_impl<double>(candidates, stop_at_count, stop_at_delta);
  return greedy_impl<float>(candidates, stop_at_count, stop_at_delta);
}

template <typename Real>
std::size_t SpectralEngine::greedy_impl(std::span<const std::uint32_t> candidates, std::size_t stop_at_count,
                                        float stop_at_delta) {
  // An entry's key is an upper bound on the candidate's Delta, exact at
  // `solved_at` (the insertion count when it was solved; kNever = only the
  // bound 1 of the start). Order: larger key first, then lower rank (the
  // seeded order settles ties, so the result depends on the seed and not on
  // the grid layout).
  constexpr std::uint32_t kNever = std::numeric_limits<std::uint32_t>::max();
  struct Entry {
    Real key;
    std::uint32_t rank;
    std::uint32_t id;
    std::uint32_t solved_at;
  };
  const auto below = [](const Entry& a, const Entry& b) { return a.key < b.key || (a.key == b.key && a.rank > b.rank); };
  std::vector<Entry> heap;
  heap.reserve(candidates.size());
  // Delta <= k(x, x) = 1 before anything is known.
  for (const std::uint32_t id : candidates)
    if (!is_sample_[id]) heap.push_back({Real(1), points_[id].rank, id, kNever});
  std::make_heap(heap.begin(), heap.end(), below);
  const std::size_t cap = std::max<std::size_t>(config_.max_neighbours, 16);
  LocalSystem<Real> system(cap);
  const Real floor = static_cast<Real>(stop_at_delta);
  const std::size_t before = sample_count_;
  // Per grid cell, the insertion count after its last insertion (0 = none in
  // this call): a solved key whose grid neighbourhood saw no insertion since
  // is still exact, and a leading exact key is accepted without a solve.
  std::vector<std::uint32_t> cell_changed(cells_.size(), 0u);
  std::uint32_t inserted = 0;
  const auto still_exact = [&](const Entry& e) {
    if (e.solved_at == kNever) return false;
    const KernelPoint& qp = points_[e.id];
    const std::uint32_t c = qp.cell;
    const std::uint32_t end = nbr_ring_end_[c * (max_rings_ + 1) + rings_for(qp.alpha)];
    for (std::uint32_t k = nbr_begin_[c]; k < end; ++k)
      if (cell_changed[nbr_cells_[k].cell] > e.solved_at) return false;
    return true;
  };
  while (sample_count_ < stop_at_count && !heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), below);
    Entry top = heap.back();
    heap.pop_back();
    if (!(top.key > floor)) break;  // every other bound is at most this one
    if (!still_exact(top)) {
      // The exact Delta (a solve that stops only at the floor: an exact key
      // stays valid until a sample lands near it, where an early-exit bound
      // would bring the candidate back to the top again and again).
      top.key = delta<Real>(top.id, floor, Visibility::kAll, system);
      top.solved_at = inserted;
      if (!(top.key > floor)) continue;  // never a sample now
      if (!heap.empty() && below(top, heap.front())) {
        heap.push_back(top);
        std::push_heap(heap.begin(), heap.end(), below);
        continue;
      }
    }
    insert_sample(top.id, static_cast<float>(top.key));
    cell_changed[points_[top.id].cell] = ++inserted;
  }
  counters_ += system.counters;
  return sample_count_ - before;
}

namespace {

/// An entry of a pool point's neighbour list in eliminate(): the neighbour's
/// place in the pool and the crowding weight the pair adds to both.
struct CrowdingPair {
  std::uint32_t neighbour;
  float weight;
};

/// splitmix64 finaliser of (seed, index): a point's pool membership depends
/// on the seed and its input index alone.
inline double pool_draw(std::uint64_t seed, std::uint32_t input_index) {
  std::uint64_t h = seed * 0x9e3779b97f4a7c15ull + input_index;
  h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ull;
  h = (h ^ (h >> 27)) * 0x94d049bb133111ebull;
  h ^= h >> 31;
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

}  // namespace

std::size_t SpectralEngine::eliminate(std::span<const std::uint32_t> candidates, std::size_t stop_at_count,
                                      float stop_at_spacing, float pool_fraction) {
  constexpr std::uint32_t kNotInPool = std::numeric_limits<std::uint32_t>::max();
  if (pool_slot_.size() != points_.size()) pool_slot_.assign(points_.size(), kNotInPool);
  // The pool in local order (by grid cell): consecutive weight queries then
  // read the same few cells, where the candidates' processing order sent
  // every query to other cells (cache misses were most of the weight pass).
  // The result does not depend on this order: the heap's order is total.
  std::vector<std::uint32_t> pool;
  pool.reserve(candidates.size());
  const double fraction = pool_fraction;
  for (const std::uint32_t id : candidates)
    if (!is_sample_[id] && (fraction >= 1.0 || pool_draw(config_.seed, input_of_[id]) < fraction)) pool.push_back(id);
  radix_sort(pool, static_cast<std::uint32_t>(std::bit_width(points_.size())));
  for (std::uint32_t i = 0; i < pool.size(); ++i) pool_slot_[pool[i]] = i;
  const std::size_t m = pool.size();
  last_elimination_weight_ = 0.0;
  if (m == 0) return 0;

  // Crowding weight of a pair at squared kernel distance d2 (< reach^2).
  const float reach = config_.elimination_reach, reach2 = reach * reach;
  const float d_min = config_.elimination_limit_rel * reach;
  const auto crowding = [reach, d_min](float d2) {
    const float u = 1.0f - std::max(std::sqrt(d2), d_min) / reach;
    const float u2 = u * u, u4 = u2 * u2;
    return u4 * u4;
  };

  // Weights and neighbour lists, in parallel over fixed blocks of the pool
  // (so the lists come out in pool order whatever the thread count). Each
  // point's sum runs over its neighbours sorted by rank: the weights do not
  // depend on the grid layout or on the slot order of a cell.
  constexpr std::size_t kBlock = 2048;
  const std::size_t blocks = (m + kBlock - 1) / kBlock;
  std::vector<std::vector<CrowdingPair>> block_pairs(blocks);
  std::vector<std::uint32_t> list_end(m);  // per pool point: end of its list within its block
  std::vector<double> weight(m);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks, 1), [&](const tbb::blocked_range<std::size_t>& r) {
    struct Found {
      std::uint32_t rank;
      std::uint32_t neighbour;  // pool place, or kNotInPool for a fixed sample
      float weight;
    };
    std::vector<Found> found;
    for (std::size_t b = r.begin(); b != r.end(); ++b) {
      std::vector<CrowdingPair>& out = block_pairs[b];
      for (std::size_t i = b * kBlock; i < std::min(m, (b + 1) * kBlock); ++i) {
        const KernelPoint& qp = points_[pool[i]];
        found.clear();
        // Farthest positional reach: the pair's scale is at least the query's.
        const float reach_m2 = reach2 / qp.alpha;
        const BallAgainstCells ball(*this, qp, reach_m2);
        const std::uint32_t c = qp.cell;
        const std::uint32_t end = nbr_ring_end_[c * (max_rings_ + 1) + rings_for(radius2_ / reach_m2)];
        for (std::uint32_t k = nbr_begin_[c]; k < end; ++k) {
          const NeighbourCell nb = nbr_cells_[k];
          if (k != nbr_begin_[c] && ball.misses(nb)) continue;
          // Pool points of the cell.
          for (std::uint32_t j = cell_begin_[nb.cell]; j < cell_begin_[nb.cell + 1]; ++j) {
            const std::uint32_t slot = pool_slot_[j];
            if (slot == kNotInPool || j == pool[i]) continue;
            const KernelPoint& jp = points_[j];
            const float dx = jp.p[0] - qp.p[0], dy = jp.p[1] - qp.p[1], dz = jp.p[2] - qp.p[2];
            const float dp2 = dx * dx + dy * dy + dz * dz;
            if (dp2 >= reach_m2) continue;
            const SampleAttributes a{{jp.n[0], jp.n[1], jp.n[2]}, {jp.c[0], jp.c[1], jp.c[2]}};
            const float d2 = add_attribute_d2(std::max(qp.alpha, jp.alpha) * dp2, a, qp);
            if (d2 < reach2) found.push_back({jp.rank, slot, crowding(d2)});
          }
          // The current samples of the cell: fixed neighbours.
          const CellInfo& cell = cells_[nb.cell];
          for (std::uint32_t s = cell.begin; s < cell.begin + cell.count; ++s) {
            const SamplePosition& sp = slot_positions_[s];
            const float dx = sp.p[0] - qp.p[0], dy = sp.p[1] - qp.p[1], dz = sp.p[2] - qp.p[2];
            const float dp2 = dx * dx + dy * dy + dz * dz;
            if (dp2 >= reach_m2) continue;
            const float alpha_s = points_[local_order_[sp.rank]].alpha;
            const float d2 = add_attribute_d2(std::max(qp.alpha, alpha_s) * dp2, slot_attributes_[s], qp);
            if (d2 < reach2) found.push_back({sp.rank, kNotInPool, crowding(d2)});
          }
        }
        std::sort(found.begin(), found.end(), [](const Found& x, const Found& y) { return x.rank < y.rank; });
        double sum = 0.0;
        for (const Found& f : found) {
          sum += f.weight;
          if (f.neighbour != kNotInPool) out.push_back({f.neighbour, f.weight});
        }
        weight[i] = sum;
        list_end[i] = static_cast<std::uint32_t>(out.size());
      }
    }
  });
  // Lists of all blocks back to back (offsets by a prefix over the blocks).
  std::vector<std::size_t> block_offset(blocks + 1, 0);
  for (std::size_t b = 0; b < blocks; ++b) block_offset[b + 1] = block_offset[b] + block_pairs[b].size();
  const auto list = [&](std::size_t i) {
    const std::size_t b = i / kBlock;
    const std::size_t begin = i % kBlock == 0 ? 0 : list_end[i - 1];
    return std::span<const CrowdingPair>(block_pairs[b].data() + begin, list_end[i] - begin);
  };
  counters_.evaluations += m;
  counters_.gathered += block_offset[blocks];

  // Indexed 4-ary max-heap of the pool places by (weight, rank): the most
  // crowded first, ties to the higher rank (the seeded order settles them).
  // The keys sit in the entries, four children to a cache line: the heap
  // walks were most of the time with keys looked up by place.
  struct alignas(16) Entry {
    double weight;
    std::uint32_t rank;
    std::uint32_t place;
  };
  const auto above = [](const Entry& a, const Entry& b) {
    return a.weight > b.weight || (a.weight == b.weight && a.rank > b.rank);
  };
  std::vector<Entry> heap(m);
  std::vector<std::uint32_t> where(m);
  for (std::uint32_t i = 0; i < m; ++i) heap[i] = {weight[i], points_[pool[i]].rank, i};
  std::size_t size = m;
  const auto sift_down = [&](std::size_t at) {
    const Entry item = heap[at];
    while (true) {
      const std::size_t first = 4 * at + 1;
      if (first >= size) break;
      std::size_t best = first;
      const std::size_t last = std::min(first + 4, size);
      for (std::size_t k = first + 1; k < last; ++k)
        if (above(heap[k], heap[best])) best = k;
      if (!above(heap[best], item)) break;
      heap[at] = heap[best];
      where[heap[at].place] = static_cast<std::uint32_t>(at);
      at = best;
    }
    heap[at] = item;
    where[item.place] = static_cast<std::uint32_t>(at);
  };
  for (std::size_t k = m; k-- > 0;) sift_down(k);
  std::vector<std::uint8_t> alive(m, 1);
  // Below this weight no sample has a neighbour closer than stop_at_spacing
  // (a single one at that distance weighs this much); -1: no such stop.
  const double floor = stop_at_spacing > 0.0f ? static_cast<double>(crowding(stop_at_spacing * stop_at_spacing)) : -1.0;
  while (size > 0 && sample_count_ + size > stop_at_count && heap[0].weight > floor) {
    const std::uint32_t top = heap[0].place;
    alive[top] = 0;
    heap[0] = heap[--size];
    if (size > 0) sift_down(0);
    for (const CrowdingPair& p : list(top)) {
      if (!alive[p.neighbour]) continue;
      // Weights only fall: the entry moves down.
      const std::size_t at = where[p.neighbour];
      heap[at].weight -= p.weight;
      sift_down(at);
    }
  }
  last_elimination_weight_ = size > 0 ? heap[0].weight : 0.0;
  const std::size_t added = size;
  for (std::size_t i = 0; i < m; ++i) {
    if (alive[i]) insert_sample(pool[i], 0.0f);
    pool_slot_[pool[i]] = kNotInPool;
  }
  return added;
}

float relaxation_cutoff(const SpectralSamplerConfig& config) {
  // exp(-sharpness d^2) < 1e-4 beyond: a neighbour there moves no decision.
  return std::sqrt(std::log(1e4f) / config.relaxation_sharpness);
}

namespace {

/// A neighbour of a relaxing sample: position and attributes (kernel layout).
struct RelaxNeighbour {
  float d2;  ///< squared positional distance to the moving sample, kernel units
  std::uint32_t rank;
  float p[3], n[3], c[3];
};

}  // namespace

/// Scratch of one thread's relaxation.
struct SpectralEngine::RelaxScratch {
  std::vector<RelaxNeighbour> neighbours;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> slots;  ///< (rank, slot) of the cell's samples
};

std::size_t SpectralEngine::relax_cell(std::uint32_t c, float step2, RelaxScratch& scratch) {
  if (cells_[c].count == 0) return 0;
  const float sharpness = config_.relaxation_sharpness;
  const float energy_r = relaxation_cutoff(config_);
  const float energy2 = energy_r * energy_r;  // a neighbour counts within this of a candidate, kernel units^2
  const float reach_r = energy_r + std::sqrt(step2);
  const float reach = reach_r * reach_r;  // gather: every sample within energy_r of some candidate
  // The cell's samples in rank order (the slot order depends on how they
  // were inserted; the result must not).
  scratch.slots.clear();
  for (std::uint32_t slot = cells_[c].begin; slot < cells_[c].begin + cells_[c].count; ++slot)
    scratch.slots.emplace_back(slot_positions_[slot].rank, slot);
  std::sort(scratch.slots.begin(), scratch.slots.end());
  std::size_t moves = 0;
  for (const auto& [rank, unused_slot] : scratch.slots) {
    const std::uint32_t self = local_order_[rank];
    const bool by_weight = relax_below_weight_ <= 1.0f;
    if (by_weight && !(weights_[self] < relax_below_weight_)) continue;  // a fixed site
    const KernelPoint& sp = points_[self];
    const float alpha = sp.alpha;  // the moving sample keeps its scale while it moves
    // Every other sample within energy_r + the step radius of the sample's
    // current position, positionally (a candidate is within the step
    // radius of it, so this holds every sample within energy_r of any
    // candidate); reach <= the neighbourhood radius, so one ring of cells.
    scratch.neighbours.clear();
    const BallAgainstCells ball(*this, sp, reach / alpha);
    const std::uint32_t end = nbr_ring_end_[c * (max_rings_ + 1) + rings_for(alpha)];
    for (std::uint32_t k = nbr_begin_[c]; k < end; ++k) {
      const NeighbourCell nb = nbr_cells_[k];
      if (ball.misses(nb)) continue;
      const CellInfo& other = cells_[nb.cell];
      for (std::uint32_t t = other.begin; t < other.begin + other.count; ++t) {
        const SamplePosition& tp = slot_positions_[t];
        if (tp.rank == sp.rank) continue;
        const float dx = tp.p[0] - sp.p[0], dy = tp.p[1] - sp.p[1], dz = tp.p[2] - sp.p[2];
        const float d2 = alpha * (dx * dx + dy * dy + dz * dz);
        if (d2 >= reach) continue;
        const SampleAttributes& ta = slot_attributes_[t];
        scratch.neighbours.push_back(
            {d2, tp.rank, {tp.p[0], tp.p[1], tp.p[2]}, {ta.n[0], ta.n[1], ta.n[2]}, {ta.c[0], ta.c[1], ta.c[2]}});
      }
    }
    // Summed nearest first (the largest terms first, for the early exit
    // below), ties by rank: the same bits whatever the slot order.
    std::sort(scratch.neighbours.begin(), scratch.neighbours.end(), [](const RelaxNeighbour& x, const RelaxNeighbour& y) {
      return x.d2 < y.d2 || (x.d2 == y.d2 && x.rank < y.rank);
    });
    // Repulsion energy sum_t exp(-sharpness d^2): at sharpness 2 it is
    // sum_t k(x, t)^2, so 1 - energy is Delta to first order for
    // well-separated samples; sharper spreads more evenly (measured, see
    // configs/resample.yaml).
    // Stops once the partial sum exceeds `bound` (the terms are >= 0, so
    // such a candidate cannot win; an equal one still can, on rank).
    const auto energy = [&](const KernelPoint& x, float bound) {
      float e = 0.0f;
      for (const RelaxNeighbour& t : scratch.neighbours) {
        if (e > bound) break;
        const float dx = x.p[0] - t.p[0], dy = x.p[1] - t.p[1], dz = x.p[2] - t.p[2];
        const float nx = x.n[0] - t.n[0], ny = x.n[1] - t.n[1], nz = x.n[2] - t.n[2];
        const float cr = x.c[0] - t.c[0], cg = x.c[1] - t.c[1], cb = x.c[2] - t.c[2];
        const float d2 = alpha * (dx * dx + dy * dy + dz * dz) + nx * nx + ny * ny + nz * nz + cr * cr + cg * cg + cb * cb;
        if (d2 < energy2) e += exp_neg(-sharpness * d2);
      }
      return e;
    };
    // Candidates: the points within the step radius, in this cell or a
    // neighbouring one of the region (so a sample can cross cell borders).
    float best_e = energy(sp, std::numeric_limits<float>::infinity());
    std::uint32_t best = self;
    const BallAgainstCells step_ball(*this, sp, step2 / alpha);
    for (std::uint32_t k = nbr_begin_[c]; k < end; ++k) {
      const NeighbourCell nb = nbr_cells_[k];
      if (!relax_region_[nb.cell] || step_ball.misses(nb)) continue;
      const auto [first_point, end_point] = cell_points(nb.cell);
      for (std::uint32_t local = first_point; local < end_point; ++local) {
        if (is_sample_[local]) continue;
        if (by_weight && weights_[local] != weights_[self]) continue;  // each weight's region keeps its samples
        const KernelPoint& x = points_[local];
        const float dx = x.p[0] - sp.p[0], dy = x.p[1] - sp.p[1], dz = x.p[2] - sp.p[2];
        if (alpha * (dx * dx + dy * dy + dz * dz) > step2) continue;
        const float e = energy(x, best_e);
        // Ties: staying first, then the lower rank (not the visiting order).
        if (e < best_e || (e == best_e && best != self && x.rank < points_[best].rank)) best_e = e, best = local;
      }
    }
    if (best == self) continue;
    // Move: out of this cell's slots (the last slot fills the hole), into
    // the target cell's.
    CellInfo& from = cells_[c];
    const std::uint32_t last = from.begin + from.count - 1;
    for (std::uint32_t slot = from.begin; slot <= last; ++slot)
      if (slot_positions_[slot].rank == sp.rank) {
        slot_positions_[slot] = slot_positions_[last];
        slot_attributes_[slot] = slot_attributes_[last];
        --from.count;
        break;
      }
    const KernelPoint& to = points_[best];
    CellInfo& into = cells_[to.cell];
    const std::uint32_t slot = into.begin + into.count++;
    SamplePosition& pos = slot_positions_[slot];
    SampleAttributes& att = slot_attributes_[slot];
    for (int a = 0; a < 3; ++a) pos.p[a] = to.p[a], att.n[a] = to.n[a], att.c[a] = to.c[a];
    pos.rank = to.rank;
    is_sample_[self] = 0;
    is_sample_[best] = 1;
    delta_[best] = 0.0f;
    relax_moved_[c] = relax_moved_[to.cell] = relax_sweep_ + 1;
    ++moves;
  }
  return moves;
}

std::size_t SpectralEngine::relax(std::span<const std::uint32_t> region_cells, std::uint32_t sweeps, float step_radius,
                                  float only_below_weight) {
  if (sweeps == 0 || sample_count_ == 0) return 0;
  relax_below_weight_ = only_below_weight;
  // Cells in 27 classes by their coordinates modulo 3. Relaxing a cell reads
  // and writes only the cells within one of it (its samples' neighbourhoods
  // are at most one neighbourhood radius, one cell, wide; a sample moves at
  // most one cell), and two cells of one class are three cells apart on
  // some axis, so those sets never meet: a class runs in parallel with the
  // result of any serial order (Gauss-Seidel, class by class).
  std::array<std::vector<std::uint32_t>, 27> by_class;
  relax_region_.assign(cell_count(), 0);
  const auto add = [&](std::uint32_t c) {
    const CellCoord cc = cell_coord_[c];
    const auto mod3 = [](std::int32_t v) { return static_cast<std::uint32_t>(((v % 3) + 3) % 3); };
    by_class[mod3(cc.x) + 3 * mod3(cc.y) + 9 * mod3(cc.z)].push_back(c);
    relax_region_[c] = 1;
  };
  if (region_cells.empty())
    for (std::uint32_t c = 0; c < cell_count(); ++c) add(c);
  else
    for (const std::uint32_t c : region_cells) add(c);
  const float step2 = step_radius * step_radius;
  tbb::enumerable_thread_specific<RelaxScratch> scratch;
  // Per cell, 1 + the last sweep in which a sample moved out of or into it.
  // A cell with no such change within one cell since it was last relaxed
  // would make the same decisions again, i.e. none: it is skipped, which
  // changes nothing but the time.
  relax_moved_.assign(cell_count(), 0);
  std::size_t moves = 0;
  for (std::uint32_t sweep = 0; sweep < sweeps; ++sweep) {
    relax_sweep_ = sweep;
    std::atomic<std::size_t> moved{0};
    const auto active = [&](std::uint32_t c) {
      if (sweep == 0) return true;
      const std::uint32_t end = nbr_ring_end_[c * (max_rings_ + 1) + 1];
      for (std::uint32_t k = nbr_begin_[c]; k < end; ++k)
        if (relax_moved_[nbr_cells_[k].cell] >= sweep) return true;  // changed in the previous sweep or this one
      return false;
    };
    for (const std::vector<std::uint32_t>& cells : by_class)
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells.size(), 8), [&](const tbb::blocked_range<std::size_t>& r) {
        RelaxScratch& s = scratch.local();
        std::size_t count = 0;
        for (std::size_t i = r.begin(); i != r.end(); ++i)
          if (active(cells[i])) count += relax_cell(cells[i], step2, s);
        moved.fetch_add(count, std::memory_order_relaxed);
      });
    moves += moved.load();
    if (moved.load() == 0) break;  // a fixed point: further sweeps change nothing
  }
  return moves;
}

double SpectralEngine::delta_of(std::uint32_t q, Visibility visibility) const {
  LocalSystem<double> system(std::max<std::size_t>(config_.max_neighbours, 16));
  return delta<double>(q, -1.0, visibility, system);
}

std::vector<std::uint32_t> SpectralEngine::sample_indices() const {
  std::vector<std::uint32_t> out;
  out.reserve(sample_count_);
  for (std::uint32_t i = 0; i < points_.size(); ++i)
    if (is_sample_[i]) out.push_back(input_of_[i]);
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<std::uint32_t> SpectralEngine::dilate(std::span<const std::uint32_t> cells, std::uint32_t rings) {
  // Per-cell stamps allocated once with the grid, so an update's cost follows
  // the region, not the cloud; the neighbour lists answer up to max_rings_
  // without a hash lookup.
  dilated_.clear();
  std::vector<std::uint32_t> out;
  const auto add = [&](std::uint32_t id) {
    if (dilated_.insert(id)) out.push_back(id);
  };
  if (rings <= max_rings_) {
    for (const std::uint32_t c : cells)
      for (std::uint32_t k = nbr_begin_[c]; k < nbr_ring_end_[c * (max_rings_ + 1) + rings]; ++k) add(nbr_cells_[k].cell);
  } else {
    const int e = static_cast<int>(rings);
    for (const std::uint32_t c : cells) {
      const CellCoord cc = cell_coord_[c];
      for (int dx = -e; dx <= e; ++dx)
        for (int dy = -e; dy <= e; ++dy)
          for (int dz = -e; dz <= e; ++dz) {
            const std::uint32_t id = cell_map_.find(pack_cell(cc.x + dx, cc.y + dy, cc.z + dz));
            if (id != FlatCellMap::kMissing) add(id);
          }
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace facestream::resample_detail
