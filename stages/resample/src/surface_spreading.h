// Surface spreading (issue 26, `positions: surface`): moves the spectral
// samples off the input points, continuously over the surface, until they
// are spread evenly in the sampler's kernel metric (private to
// facestream_resample). The scheme is written out at the top of
// surface_spreading.cpp.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <glm/vec3.hpp>
#include <glm/gtc/type_precision.hpp>

#include "facestream/geometry/surfels.h"
#include "point_grid.h"

namespace facestream::resample_detail {

/// The parameters of one spreading run, in the sampler's kernel units
/// (positional distance over sigma_p w) unless named otherwise.
struct SpreadSettings {
  float sigma_p_m = 1e-3f;     ///< positional bandwidth, metres (> 0)
  float inv_sigma_n2 = 0.0f;   ///< 1 / sigma_n^2 of the normal term; 0 = off
  float inv_sigma_c2 = 0.0f;   ///< 1 / sigma_c^2 of the colour term (sRGB on [0, 1]); 0 = off
  std::uint32_t iterations = 8;
  float reach = 2.5f;          ///< neighbours farther than this (kernel units) do not push
  float sharpness = 1.0f;      ///< repulsion weight exp(-sharpness d^2), per kernel unit^2
  float step = 0.5f;           ///< fraction of the weighted mean offset moved per iteration, in (0, 1]
  float momentum = 0.0f;       ///< fraction of a sample's last move added to the next, in [0, 1)
  float fit_radius = 1.2f;     ///< surface fit neighbourhood, kernel units at the sample's scale
  float max_move = 0.3f;       ///< longest move of one step, kernel units at the sample's scale
  float fit_inv_sigma_n2 = 4.0f;  ///< 1 / sigma_n^2 of the fit's normal weight (0 = plain plane fit)
  float still_below_weight = 0.0f;  ///< samples of a weight below this never move (fixed neighbours); 0 = all move
};

/// The input surface the samples are projected onto: its own copy of the
/// points (positions, unit normals, colours, weights), stored cell by cell in
/// the order of its grid, so a fit reads a few contiguous runs. The one copy
/// an incremental sampler keeps of the cloud for the fit (its weights kept
/// up to date through set_weight). `cloud` must have normals; it is not
/// referenced after construction.
class SurfaceFit {
 public:
  /// `max_radius_m`: the largest fit radius (metres) that will be asked for.
  SurfaceFit(const Surfels& cloud, float max_radius_m);

  /// A point on the surface and the attributes there.
  struct Fit {
    glm::vec3 position{0.0f};
    glm::vec3 normal{0.0f};
    glm::vec3 colour{0.0f};  ///< Gaussian mean of the neighbours' colours, sRGB on [0, 1] (0 without colours)
    float weight = 1.0f;     ///< feature weight of the nearest input point
    float nearest_m = 0.0f;  ///< distance from the query to its nearest input point, metres
    bool ok = false;         ///< false where no input point lies within the radius
  };
  /// Projects `p` onto the plane of the weighted mean position and mean
  /// normal of the input points within `radius_m` of it (one step of a plane
  /// MLS projection). Weights: a Gaussian of bandwidth radius / 2 in
  /// position times exp(-|n_i - normal|^2 * inv_sigma_n2), so across a crease
  /// (the lip line) only the side whose normals agree with the sample's own
  /// counts, as in RIMLS. Thread-safe.
  Fit project(const glm::vec3& p, float radius_m, const glm::vec3& normal, float inv_sigma_n2) const;
  /// Replaces `slots` by the slots of the input points within `radius_m`
  /// of `p`, ascending: what project_near() reads for a query near `p`.
  void gather(const glm::vec3& p, float radius_m, std::vector<std::uint32_t>& slots) const;
  /// project() summing over `slots` (ascending, from gather() around a
  /// point within d of `p`, with a radius of at least radius_m + d), in their
  /// order: the same point set, so the same fit up to the order of the sums,
  /// without the grid lookups or the points of the cells off the ball.
  /// Thread-safe.
  Fit project_near(std::span<const std::uint32_t> slots, const glm::vec3& p, float radius_m, const glm::vec3& normal,
                   float inv_sigma_n2) const;

  bool has_colours() const { return has_colours_; }
  /// Input point `i`'s position, unit normal, colour (sRGB on [0, 1], 0
  /// without colours) and feature weight.
  const glm::vec3& position(std::uint32_t i) const { return positions_[slot_of_[i]]; }
  const glm::vec3& normal(std::uint32_t i) const { return normals_[slot_of_[i]]; }
  glm::vec3 colour(std::uint32_t i) const { return colour_at(slot_of_[i]); }
  float weight(std::uint32_t i) const { return weights_[slot_of_[i]]; }
  /// Sets input point `i`'s feature weight (incremental updates). Not
  /// thread-safe against project().
  void set_weight(std::uint32_t i, float w) { weights_[slot_of_[i]] = w; }

 private:
  glm::vec3 colour_at(std::uint32_t slot) const {
    return has_colours_ ? glm::vec3(colours_[slot]) * (1.0f / 255.0f) : glm::vec3(0.0f);
  }
  /// A fit's running sums over the input points in its ball.
  struct Sums {
    glm::vec3 p{0.0f}, n{0.0f}, c{0.0f};
    float total = 0.0f, nearest2 = 0.0f;
    std::uint32_t nearest = 0, nearest_slot = 0;
  };
  /// Adds input slot `s` to the sums where it lies within the radius.
  void add(std::uint32_t s, const glm::vec3& p, float r2, float inv_bw2, const glm::vec3& normal, float inv_sigma_n2,
           Sums& sums) const;
  /// The fit from the sums of `p`'s neighbours.
  Fit finish(const glm::vec3& p, Sums& sums) const;
  PointGrid grid_;
  bool has_colours_ = false;
  // Per slot, in the grid's cell order (each cell's points in input order).
  std::vector<glm::vec3> positions_;
  std::vector<glm::vec3> normals_;
  std::vector<glm::u8vec3> colours_;  ///< empty without colours
  std::vector<float> weights_;
  std::vector<std::uint32_t> input_of_;  ///< slot -> input index
  std::vector<std::uint32_t> slot_of_;   ///< input index -> slot
};

/// The samples being spread, one entry per sample (structure of arrays).
struct SpreadSamples {
  std::vector<glm::vec3> positions;
  /// Unit, from the surface fit. (The nearest input point's normal instead,
  /// which keeps the scan's normal-map detail, rendered 0.5-0.8 dB worse in
  /// Fig. 4.)
  std::vector<glm::vec3> normals;
  std::vector<glm::vec3> colours;  ///< sRGB on [0, 1]: the kernel's colour term
  std::vector<float> weights;      ///< feature weight w in (0, 1]
  std::size_t size() const { return positions.size(); }
  void resize(std::size_t n) { positions.resize(n), normals.resize(n), colours.resize(n), weights.resize(n); }
};

/// Starts each sample at its input point `indices[k]`, projected onto the
/// surface (so every output that moves is a surface-fit point, moved or
/// not); a sample of a weight below settings.still_below_weight, which never
/// moves, stays the input point itself with its own normal.
SpreadSamples samples_at_inputs(const SurfaceFit& surface, std::span<const std::uint32_t> indices,
                                const SpreadSettings& settings);

/// Moves the samples with movable[k] != 0 (movable empty = all) and a
/// weight of at least settings.still_below_weight by
/// `settings.iterations` Jacobi steps of a repulsion among neighbouring
/// samples in the kernel metric (plus settings.momentum of the sample's
/// last move), each step kept in the tangent plane and projected back onto
/// the surface; the others stay where they are (fixed
/// neighbours). A step that would leave the input surface (no input point
/// near, the boundary) is not taken. Deterministic: every step reads only
/// the previous one's positions, so any thread count gives the same bits.
/// Returns the number of sample moves made over all iterations.
std::size_t spread_on_surface(const SurfaceFit& surface, const SpreadSettings& settings, SpreadSamples& samples,
                              std::span<const std::uint8_t> movable = {});

}  // namespace facestream::resample_detail
