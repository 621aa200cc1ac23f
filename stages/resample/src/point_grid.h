// PointGrid: a uniform hash grid over 3-D positions (private to facestream_resample).
//
// Points are bucketed into cubic cells of a fixed edge length; cells are kept
// in a hash map from packed integer coordinates to a dense cell id, and the
// points of each cell are stored contiguously (CSR), so a range query visits
// a handful of short arrays instead of a tree. Cell ids are assigned in input
// order, which keeps everything built on the grid deterministic.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <unordered_map>
#include <vector>

#include <glm/vec3.hpp>

namespace facestream::resample_detail {

/// Integer cell coordinates packed into 64 bits (21 bits per axis, offset so
/// that negative coordinates work). Clouds spanning more than 2^20 cells per
/// axis are rejected by the callers' cell-size choice (they clamp it).
inline std::uint64_t pack_cell(std::int64_t x, std::int64_t y, std::int64_t z) {
  constexpr std::int64_t kOffset = 1 << 20;
  return (static_cast<std::uint64_t>(x + kOffset) << 42) | (static_cast<std::uint64_t>(y + kOffset) << 21) |
         static_cast<std::uint64_t>(z + kOffset);
}

struct CellCoord {
  std::int32_t x, y, z;
};

/// Open-addressing map from packed cell coordinates (pack_cell) to dense
/// cell ids: one flat array probed linearly, so the 125 lookups per cell of a
/// neighbour-list build stay in a few cache lines instead of chasing the
/// nodes of a std::unordered_map.
class FlatCellMap {
 public:
  static constexpr std::uint32_t kMissing = 0xffffffffu;
  /// Empties the map and sizes it for `count` cells (load factor <= 1/2).
  void reset(std::size_t count) {
    std::size_t cap = 16;
    while (cap < 2 * count) cap <<= 1;
    mask_ = cap - 1;
    size_ = 0;
    keys_.assign(cap, kEmpty);
    values_.assign(cap, kMissing);
  }
  /// Inserts `key` -> `value`; the key must not be present yet. Grows the
  /// table (doubling) to keep the load factor at most 1/2.
  void insert(std::uint64_t key, std::uint32_t value) {
    if (2 * (size_ + 1) > keys_.size()) grow();
    place(key, value);
    ++size_;
  }
  /// The value of `key`, or kMissing.
  std::uint32_t find(std::uint64_t key) const {
    if (keys_.empty()) return kMissing;
    for (std::size_t slot = hash(key) & mask_;; slot = (slot + 1) & mask_) {
      if (keys_[slot] == key) return values_[slot];
      if (keys_[slot] == kEmpty) return kMissing;
    }
  }

 private:
  // pack_cell never produces all ones (its top bit is always clear).
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};
  static std::size_t hash(std::uint64_t h) {
    h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ull;  // splitmix64 finaliser
    h = (h ^ (h >> 27)) * 0x94d049bb133111ebull;
    return static_cast<std::size_t>(h ^ (h >> 31));
  }
  void place(std::uint64_t key, std::uint32_t value) {
    std::size_t slot = hash(key) & mask_;
    while (keys_[slot] != kEmpty) slot = (slot + 1) & mask_;
    keys_[slot] = key;
    values_[slot] = value;
  }
  void grow() {
    std::vector<std::uint64_t> keys = std::move(keys_);
    std::vector<std::uint32_t> values = std::move(values_);
    const std::size_t cap = std::max<std::size_t>(16, 2 * keys.size());
    mask_ = cap - 1;
    keys_.assign(cap, kEmpty);
    values_.assign(cap, kMissing);
    for (std::size_t k = 0; k < keys.size(); ++k)
      if (keys[k] != kEmpty) place(keys[k], values[k]);
  }
  std::size_t mask_ = 0;
  std::size_t size_ = 0;
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint32_t> values_;
};

class PointGrid {
 public:
  PointGrid() = default;
  /// Buckets `points` into cells of edge `cell_size` (metres, > 0) anchored at
  /// `origin`. The caller keeps `points` alive only during construction.
  PointGrid(std::span<const glm::vec3> points, float cell_size, glm::vec3 origin) { build(points, cell_size, origin); }

  void build(std::span<const glm::vec3> points, float cell_size, glm::vec3 origin) {
    cell_size_ = cell_size;
    inv_cell_ = 1.0f / cell_size;
    origin_ = origin;
    const std::size_t n = points.size();
    cell_of_.resize(n);
    map_.reset(n / 16 + 16);
    coords_.clear();
    std::vector<std::uint32_t> counts;
    for (std::size_t i = 0; i < n; ++i) {
      const CellCoord c = coord_of(points[i]);
      const std::uint64_t key = pack_cell(c.x, c.y, c.z);
      std::uint32_t id = map_.find(key);
      if (id == FlatCellMap::kMissing) {
        id = static_cast<std::uint32_t>(coords_.size());
        map_.insert(key, id);
        coords_.push_back(c);
        counts.push_back(0);
      }
      cell_of_[i] = id;
      ++counts[id];
    }
    begin_.assign(coords_.size() + 1, 0);
    for (std::size_t c = 0; c < coords_.size(); ++c) begin_[c + 1] = begin_[c] + counts[c];
    items_.resize(n);
    std::vector<std::uint32_t> fill(begin_.begin(), begin_.end() - 1);
    for (std::size_t i = 0; i < n; ++i) items_[fill[cell_of_[i]]++] = static_cast<std::uint32_t>(i);
  }

  float cell_size() const { return cell_size_; }
  std::size_t cell_count() const { return coords_.size(); }
  CellCoord coord_of(const glm::vec3& p) const {
    return {static_cast<std::int32_t>(std::floor((p.x - origin_.x) * inv_cell_)),
            static_cast<std::int32_t>(std::floor((p.y - origin_.y) * inv_cell_)),
            static_cast<std::int32_t>(std::floor((p.z - origin_.z) * inv_cell_))};
  }
  const CellCoord& coord(std::uint32_t cell) const { return coords_[cell]; }
  /// Dense id of the cell at `c`, or -1 if no point lies in it.
  std::int64_t find(const CellCoord& c) const {
    const std::uint32_t id = map_.find(pack_cell(c.x, c.y, c.z));
    return id == FlatCellMap::kMissing ? -1 : static_cast<std::int64_t>(id);
  }
  std::uint32_t cell_of(std::uint32_t point) const { return cell_of_[point]; }
  /// Input indices of the points in `cell`, in input order.
  std::span<const std::uint32_t> points_in(std::uint32_t cell) const {
    return {items_.data() + begin_[cell], begin_[cell + 1] - begin_[cell]};
  }

  /// Offset of `cell`'s first point in the CSR order (cells are contiguous).
  std::uint32_t cell_begin(std::uint32_t cell) const { return begin_[cell]; }
  /// Dense ids of the non-empty cells in the 3x3x3 block around `cell` (itself included).
  std::vector<std::uint32_t> neighbours_of(std::uint32_t cell) const {
    std::vector<std::uint32_t> out;
    const CellCoord c = coords_[cell];
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const std::int64_t id = find({c.x + dx, c.y + dy, c.z + dz});
          if (id >= 0) out.push_back(static_cast<std::uint32_t>(id));
        }
    return out;
  }

  /// Calls fn(begin, end) with the CSR range (cell_begin) of every non-empty
  /// cell overlapping the cube of half-width `radius` around `p`, in the same
  /// order as for_each_near: for data stored in the grid's cell order.
  template <typename Fn>
  void for_each_cell_near(const glm::vec3& p, float radius, Fn&& fn) const {
    const CellCoord lo = coord_of(p - glm::vec3(radius));
    const CellCoord hi = coord_of(p + glm::vec3(radius));
    for (std::int32_t x = lo.x; x <= hi.x; ++x)
      for (std::int32_t y = lo.y; y <= hi.y; ++y)
        for (std::int32_t z = lo.z; z <= hi.z; ++z) {
          const std::int64_t cell = find({x, y, z});
          if (cell >= 0) fn(begin_[static_cast<std::size_t>(cell)], begin_[static_cast<std::size_t>(cell) + 1]);
        }
  }

  /// Calls fn(point index) for every point in the cells overlapping the cube
  /// of half-width `radius` around `p` (a superset of the ball; callers filter).
  template <typename Fn>
  void for_each_near(const glm::vec3& p, float radius, Fn&& fn) const {
    for_each_cell_near(p, radius, [&](std::uint32_t begin, std::uint32_t end) {
      for (std::uint32_t k = begin; k < end; ++k) fn(items_[k]);
    });
  }

 private:
  float cell_size_ = 1.0f;
  float inv_cell_ = 1.0f;
  glm::vec3 origin_{0.0f};
  FlatCellMap map_;
  std::vector<CellCoord> coords_;
  std::vector<std::uint32_t> begin_;
  std::vector<std::uint32_t> items_;
  std::vector<std::uint32_t> cell_of_;
};

/// A cell edge that keeps a cloud of extent `extent` (metres) within the 2^20
/// cells per axis that pack_cell() supports: max(wanted, extent / 2^19).
inline float clamp_cell_size(float wanted, float extent) {
  return std::max(wanted, extent / static_cast<float>(1 << 19) + 1e-30f);
}

}  // namespace facestream::resample_detail
