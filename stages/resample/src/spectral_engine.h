// SpectralEngine: the sampling state behind SpectralSampler and
// IncrementalSpectralSampler (private to facestream_resample). The maths and
// the parallel scheme are described at the top of spectral_sampler.cpp.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>
#include <span>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include <sys/mman.h>

#include <glm/vec3.hpp>

#include "facestream/core/progress.h"
#include "facestream/geometry/surfels.h"
#include "facestream/resample/spectral_sampler.h"
#include "point_grid.h"

namespace facestream::resample_detail {

/// Which accepted samples a query sees.
enum class Visibility : std::uint8_t {
  kEarlierRank,  ///< only samples processed before the query (the threshold pass)
  kAll,          ///< every current sample (top-up after the pass)
  kAllButSelf,   ///< every current sample except the query (leave-one-out for trimming)
};

/// One point in kernel layout: position relative to the cloud centre
/// (metres), normal / sigma_n, colour / sigma_c, and the per-query positional
/// factor alpha = 1 / (sigma_p w)^2. 48 bytes, so one gather is one cache line.
struct alignas(16) KernelPoint {
  float p[3];
  float n[3];
  float c[3];
  float alpha;
  std::uint32_t rank;  ///< position in the processing order
  std::uint32_t cell;  ///< grid cell
};

/// A sample as stored in its cell's slot range: a copy of the point's kernel
/// coordinates, so a gather streams through a few contiguous slots instead of
/// chasing ids into the 48-byte-per-point array.
/// Split hot/cold: the distance test of a gather reads the position and rank
/// of every sample in a visited cell (16 bytes, four per cache line), the
/// normal and colour only of those inside the query's positional ball.
struct alignas(16) SamplePosition {
  float p[3];
  std::uint32_t rank;  ///< unique per point, so it also identifies the sample
};
struct SampleAttributes {
  float n[3];
  float c[3];
};

/// Hot per-cell data in one cache-friendly record.
struct CellInfo {
  float lo[3];          ///< box corner (metres, relative to the cloud centre)
  std::uint32_t begin;  ///< first slot (= first local point) of the cell
  std::uint32_t count;  ///< samples in the cell
  std::uint32_t stamp;  ///< batch that last inserted into the cell
};

/// An entry of a cell's neighbour list: the neighbour and its offset in
/// cells, from which a query computes the neighbour's box without loading it.
struct NeighbourCell {
  std::uint32_t cell;
  std::int8_t offset[3];  ///< per axis, within +-max_rings_ (<= BallAgainstCells::kMaxOffset)
};

struct Neighbour {
  float d2;  ///< squared scaled distance to the query
  std::uint32_t rank;
  std::uint32_t slot;  ///< where its data sits in slot_positions_ / slot_attributes_ (hot after the gather)
};

/// Growable scratch of gathered neighbours. Unlike std::vector, making room
/// leaves the new tail uninitialised: the gather writes every sample of a
/// cell there speculatively and keeps a prefix (zero-filling that tail was a
/// tenth of the gather's instructions).
class NeighbourBuffer {
 public:
  std::size_t size() const { return size_; }
  Neighbour* data() { return data_.get(); }
  const Neighbour& operator[](std::size_t i) const { return data_[i]; }
  void clear() { size_ = 0; }
  /// Room for `extra` entries past size(), contents kept; returns data().
  Neighbour* reserve_tail(std::size_t extra) {
    if (size_ + extra > capacity_) {
      const std::size_t cap = std::max(size_ + extra, 2 * capacity_);
      std::unique_ptr<Neighbour[]> grown(new Neighbour[cap]);
      std::copy(data_.get(), data_.get() + size_, grown.get());
      data_ = std::move(grown);
      capacity_ = cap;
    }
    return data_.get();
  }
  /// Sets the size to `n` <= size() + the last reserve_tail's room.
  void set_size(std::size_t n) { size_ = n; }

 private:
  std::unique_ptr<Neighbour[]> data_;
  std::size_t size_ = 0, capacity_ = 0;
};

/// A set of small integer ids (grid cells) that empties in O(1): one stamp
/// per id, and clear() moves to the next stamp (refilling only when the
/// stamp wraps around), so a region-sized operation never touches every id.
class StampSet {
 public:
  explicit StampSet(std::size_t ids = 0) : stamps_(ids, 0u) {}
  void clear() {
    if (++stamp_ == 0) {
      std::fill(stamps_.begin(), stamps_.end(), 0u);
      stamp_ = 1;
    }
  }
  /// Adds `id` (< ids); true if it was not in the set.
  bool insert(std::uint32_t id) {
    if (stamps_[id] == stamp_) return false;
    stamps_[id] = stamp_;
    return true;
  }

 private:
  std::vector<std::uint32_t> stamps_;
  std::uint32_t stamp_ = 1;
};

template <typename Real>
struct LocalSystem;

/// Allocator for the engine's large per-point arrays (tens of MB at 1M
/// points): blocks of 4 MiB or more are 2 MiB aligned and marked
/// MADV_HUGEPAGE, so the kernel backs them with huge pages where transparent
/// huge pages are allowed ("madvise" mode). First-touch page faults were a
/// tenth of a 1M-point run on 4 KiB pages; contents are unaffected.
template <typename T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() = default;
  template <typename U>
  HugePageAllocator(const HugePageAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    void* p = nullptr;
    if (bytes >= kHugeThreshold) {
      const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
      if (posix_memalign(&p, kHugePage, rounded) != 0) throw std::bad_alloc();
      madvise(p, rounded, MADV_HUGEPAGE);  // advisory: failure just means 4 KiB pages
    } else {
      p = std::malloc(std::max<std::size_t>(bytes, 1));
      if (!p) throw std::bad_alloc();
    }
    return static_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t) noexcept { std::free(p); }
  template <typename U>
  bool operator==(const HugePageAllocator<U>&) const noexcept { return true; }

 private:
  static constexpr std::size_t kHugePage = std::size_t{2} << 20;
  static constexpr std::size_t kHugeThreshold = std::size_t{4} << 20;
};
template <typename T>
using HugeVector = std::vector<T, HugePageAllocator<T>>;

/// Work counters of the threshold passes and trims (diagnostics: where the
/// time goes; they never change a result).
struct EngineCounters {
  std::size_t evaluations = 0;      ///< Delta evaluations (gathers started)
  std::size_t hard_rejections = 0;  ///< settled by the hard-disk test (A3b) during the gather
  std::size_t gathered = 0;         ///< neighbours collected by completed gathers
  std::size_t solved_rows = 0;      ///< Cholesky rows computed
  std::size_t resolves = 0;         ///< phase-B re-solves (conflicts), parallel and serial
  EngineCounters& operator+=(const EngineCounters& o) {
    evaluations += o.evaluations, hard_rejections += o.hard_rejections, gathered += o.gathered;
    solved_rows += o.solved_rows, resolves += o.resolves;
    return *this;
  }
};

/// Distance (kernel units) beyond which a sample adds less than 1e-4 to a
/// relaxation candidate's repulsion energy.
float relaxation_cutoff(const SpectralSamplerConfig& config);

class SpectralEngine {
 public:
  /// Builds the kernel layout and grid of `cloud` (already validated) at
  /// sigma_p (metres); `order` is the processing order (input indices).
  /// The grid stays valid for sigma_p up to `headroom` (>= 1) times this one;
  /// a larger headroom means coarser cells, so more samples tested per query.
  SpectralEngine(const Surfels& cloud, const SpectralSamplerConfig& config, float sigma_p_m,
                 std::span<const std::uint32_t> order, float headroom = kScaleHeadroom);
  ~SpectralEngine();

  /// Headroom while sigma_p is still unknown (the area estimate can be off by
  /// tens of percent); once the pilot has predicted it, kPredictedHeadroom.
  static constexpr float kScaleHeadroom = 1.6f;
  static constexpr float kPredictedHeadroom = 1.15f;

  /// Changes sigma_p (metres) and drops every sample. Returns false if the
  /// grid is too fine for it (the caller must rebuild).
  bool rescale(float sigma_p_m);
  float sigma_p_m() const { return sigma_p_m_; }
  void clear_samples();

  /// Threshold pass over `candidates` (local ids, in processing order): accept
  /// a candidate when Delta > tau. Stops once sample_count() reaches
  /// `stop_at_count`. Reports progress over [p0, p1]. Returns samples added.
  std::size_t threshold_pass(std::span<const std::uint32_t> candidates, float tau, Visibility visibility,
                             std::size_t stop_at_count, const ProgressFn& progress, std::string_view phase,
                             double p0, double p1);
  /// Removes samples, smallest leave-one-out Delta first (lazy min-heap), until
  /// sample_count() == count. Returns the number removed.
  std::size_t trim_to(std::size_t count);
  /// Greedy maximum-Delta selection over `candidates` (local ids, not yet
  /// samples; design note 4.6): repeatedly accepts the candidate with the
  /// largest Delta against all current samples (ties: lowest rank), until
  /// sample_count() reaches `stop_at_count` or the largest Delta is at or
  /// below `stop_at_delta`. Lazy: a max-heap of upper bounds (Delta only
  /// falls as samples are added), a popped bound is re-evaluated and
  /// re-pushed unless it still beats the next one. Sequential, so the same
  /// for any thread count. Returns the samples added.
  std::size_t greedy_select(std::span<const std::uint32_t> candidates, std::size_t stop_at_count, float stop_at_delta);

  /// Weighted sample elimination ("Sample elimination" in
  /// spectral_sampler.cpp): the pool points of `candidates` (local ids, not
  /// yet samples; a point is in the pool when a hash of the seed and its
  /// input index falls below `pool_fraction`) all start as
  /// samples, each weighted by its crowding sum_j (1 - max(d, d_min) / d_max)^8
  /// over the pool points and the current samples within d_max (kernel
  /// units, the pair's mean positional scale); the most crowded pool point
  /// (ties: higher rank) is removed and its neighbours' weights lowered,
  /// until sample_count() would drop below `stop_at_count` or the largest
  /// weight is at or below that of one neighbour at `stop_at_spacing` kernel
  /// units (<= 0: no such stop). The current samples stay (fixed
  /// neighbours). Sequential after a parallel weight pass whose sums run in
  /// rank order, so the same for any thread count. Returns the samples added.
  std::size_t eliminate(std::span<const std::uint32_t> candidates, std::size_t stop_at_count, float stop_at_spacing,
                        float pool_fraction);
  /// Largest crowding weight left when the last eliminate() stopped (0 if none).
  double last_elimination_weight() const { return last_elimination_weight_; }

  /// Relaxation sweeps ("Relaxation" in spectral_sampler.cpp): each sweep
  /// moves every sample of `region_cells` (empty = every cell), one by one,
  /// to the point of the region within `step_radius` (kernel units at the
  /// sample's scale) that has the least repulsion energy sum_t k(x, t)^2
  /// against the other samples (at sharpness 2: the largest Delta to first order). Samples
  /// outside the region stay (fixed neighbours), so nothing outside
  /// changes; the count is kept. The same for any thread count (cells in 8
  /// classes by coordinates modulo 3, a class in parallel). Returns the moves made.
  /// step_radius + relaxation_cutoff() must not exceed neighbourhood_radius.
  /// With `only_below_weight` <= 1, only the samples of a feature weight
  /// below it move, each only to points of its own weight; the others are
  /// fixed sites (positions: surface relaxes its still feature samples so).
  std::size_t relax(std::span<const std::uint32_t> region_cells, std::uint32_t sweeps, float step_radius,
                    float only_below_weight = kRelaxEveryWeight);
  /// relax()'s default: every sample may move, to any point.
  static constexpr float kRelaxEveryWeight = 2.0f;

  /// Delta of local point `q` against the current samples (double arithmetic
  /// regardless of the config; for tests and diagnostics).
  double delta_of(std::uint32_t q, Visibility visibility) const;

  /// Work done since construction (or the last reset_counters()).
  const EngineCounters& counters() const { return counters_; }
  void reset_counters() { counters_ = {}; }

  std::size_t size() const { return points_.size(); }
  std::size_t sample_count() const { return sample_count_; }
  /// Input indices of the current samples, ascending.
  std::vector<std::uint32_t> sample_indices() const;
  /// Local ids of all points in processing order.
  std::span<const std::uint32_t> local_order() const { return local_order_; }
  std::uint32_t local_of(std::uint32_t input_index) const { return local_of_[input_index]; }
  std::uint32_t input_of(std::uint32_t local) const { return input_of_[local]; }
  bool is_sample(std::uint32_t local) const { return is_sample_[local] != 0; }

  // Incremental support.
  void set_weight(std::uint32_t local, float w);
  /// Hints that set_weight / cell_of of `local` come soon.
  void prefetch_point(std::uint32_t local) const {
    __builtin_prefetch(&points_[local], 1);
    __builtin_prefetch(&weights_[local], 1);
  }
  std::size_t cell_count() const { return cell_begin_.size() - 1; }
  float cell_size_m() const { return cell_size_; }
  std::uint32_t cell_of(std::uint32_t local) const { return points_[local].cell; }
  std::uint32_t rank_of(std::uint32_t local) const { return points_[local].rank; }
  /// Cells within Chebyshev distance `rings` of any of `cells` (including
  /// them), ascending, each once. Not thread-safe (one StampSet).
  std::vector<std::uint32_t> dilate(std::span<const std::uint32_t> cells, std::uint32_t rings);
  /// Local ids of the points in `cell` (contiguous, sorted by rank).
  std::pair<std::uint32_t, std::uint32_t> cell_points(std::uint32_t cell) const {
    return {cell_begin_[cell], cell_begin_[cell + 1]};
  }
  void remove_sample(std::uint32_t local);
  /// Removes every sample of `cell` at once (O(points in the cell), no slot
  /// search); returns how many there were.
  std::size_t clear_cell(std::uint32_t cell);

 private:
  template <typename Real>
  friend struct LocalSystem;
  struct BallAgainstCells;
  template <typename Real>
  std::size_t threshold_pass_impl(std::span<const std::uint32_t> candidates, float tau, Visibility visibility,
                                  std::size_t stop_at_count, const ProgressFn& progress, std::string_view phase,
                                  double p0, double p1);
  template <typename Real>
  std::size_t trim_impl(std::size_t count);
  template <typename Real>
  std::size_t greedy_impl(std::span<const std::uint32_t> candidates, std::size_t stop_at_count, float stop_at_delta);
  template <typename Real>
  Real delta(std::uint32_t q, Real stop_below, Visibility visibility, LocalSystem<Real>& system) const;
  /// Collects the visible samples within the neighbourhood radius of `q`,
  /// nearest first. If one lies within sqrt(reject_d2) (kernel units), stops
  /// and returns its squared distance instead (a certain rejection, see A3b);
  /// returns a negative value otherwise.
  float gather(std::uint32_t q, Visibility visibility, NeighbourBuffer& out, float reject_d2) const;
  /// True if a sample inserted in the current batch (of rank below q's, if
  /// `earlier_rank_only`) lies inside q's kernel ball, so the Delta that
  /// phase A computed for q may be stale. Conservative by a relative 1e-5.
  bool touched_in_batch(std::uint32_t q, bool earlier_rank_only) const;
  /// True if one of the points `locals` lies inside q's kernel ball (the
  /// same conservative test).
  bool near_any(std::uint32_t q, std::span<const std::uint32_t> locals) const;
  /// The conflict tests' kernel-ball test of a sample at `p` with attributes
  /// `a` against query `qp`: the gather's distance, compared with a limit
  /// larger by a relative 1e-5, so a borderline sample is never missed to
  /// rounding.
  bool in_conflict_ball(const KernelPoint& qp, const float (&p)[3], const SampleAttributes& a) const;
  float conflict_limit() const { return radius2_ * (1.0f + 1e-5f); }
  struct RelaxScratch;
  /// One relaxation step of the samples of `c`, in rank order; returns the moves.
  std::size_t relax_cell(std::uint32_t c, float step2, RelaxScratch& scratch);
  void insert_sample(std::uint32_t local, float delta);
  /// insert_sample without the count: touches only the sample's cell and
  /// its own point, so different cells may be filled concurrently.
  void place_sample(std::uint32_t local, float delta);
  std::uint32_t rings_for(float alpha) const;
  void build_grid();

  SpectralSamplerConfig config_;
  float sigma_p_m_ = 0.0f;
  float grid_sigma_p_m_ = 0.0f;  ///< sigma_p the grid was sized for
  float w_cell_ = 1.0f;          ///< weight the cell size assumes
  float cell_size_ = 0.0f;
  std::uint32_t max_rings_ = 1;
  std::vector<float> ring_alpha_;  ///< alpha >= ring_alpha_[k]: the query fits in k rings
  float radius2_ = 9.0f;
  float extent_ = 0.0f;  ///< bounding-box diagonal (metres), bounds the cell count per axis

  HugeVector<KernelPoint> points_;  ///< local order: by cell, then rank
  std::vector<float> weights_;       ///< local order
  std::vector<std::uint32_t> input_of_;
  std::vector<std::uint32_t> local_of_;
  std::vector<std::uint32_t> local_order_;

  // Grid: cells in first-seen input order; points of a cell are contiguous.
  std::vector<CellCoord> cell_coord_;
  std::vector<std::uint32_t> cell_begin_;
  std::vector<std::uint32_t> nbr_begin_;     ///< per cell: offset into nbr_cells_
  std::vector<NeighbourCell> nbr_cells_;     ///< neighbour cells, by ring
  std::vector<std::uint32_t> nbr_ring_end_;  ///< per cell and ring 0..max_rings_: end offset
  FlatCellMap cell_map_;

  // Samples: the samples of cell c are slots cells_[c].begin + k, k < cells_[c].count.
  std::vector<CellInfo> cells_;
  HugeVector<SamplePosition> slot_positions_;
  HugeVector<SampleAttributes> slot_attributes_;
  std::uint32_t batch_stamp_ = 0;
  StampSet dilated_;  ///< cells of the current dilation
  std::vector<std::uint32_t> batch_first_;  ///< per cell: its sample count when this batch first inserted into it
  std::vector<std::uint8_t> is_sample_;
  std::vector<float> delta_;  ///< Delta at acceptance (or last evaluation; 0 after a relaxation move)
  // relax(): per cell, in the region (1) or not; 1 + the last sweep a sample
  // moved out of or into it; the current sweep.
  std::vector<std::uint8_t> relax_region_;
  std::vector<std::uint32_t> relax_moved_;
  std::uint32_t relax_sweep_ = 0;
  float relax_below_weight_ = kRelaxEveryWeight;  ///< relax(): only samples below this weight move
  std::size_t sample_count_ = 0;
  EngineCounters counters_;
  // eliminate(): per point, its place in the current pool (kNotInPool
  // outside a call; reset through the pool list, so a call costs the region).
  std::vector<std::uint32_t> pool_slot_;
  double last_elimination_weight_ = 0.0;
};

}  // namespace facestream::resample_detail
