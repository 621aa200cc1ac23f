// Baseline point-cloud simplifiers the spectral sampler is compared with
// (issue 4): uniform random, voxel grid and Poisson-disk dart throwing. Each
// returns a subset of the input (indices), so every method keeps the input's
// positions, normals and colours and the metrics compare like with like.
//
// YAML: the `resample.baselines` block of configs/resample.yaml.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "facestream/core/config.h"
#include "facestream/geometry/surfels.h"

namespace facestream {

/// The `resample.baselines` block.
struct BaselineConfig {
  std::uint64_t seed = 1;  ///< random order / random choice
  /// Voxel and Poisson searches stop within this fraction of the count, then
  /// the few extra or missing points are dropped or added at random, > 0.
  float target_tolerance_rel = 0.005f;
  std::uint32_t max_search_passes = 24;  ///< cap on voxel / radius search passes (>= 1)

  static BaselineConfig from_config(const ConfigNode& node);
};

struct BaselineSampling {
  std::vector<std::uint32_t> indices;  ///< selected input indices, ascending, exactly the count asked for
  float parameter_mm = 0.0f;           ///< voxel edge or disk radius found (millimetres); 0 for uniform
  std::uint32_t search_passes = 0;     ///< passes over the input spent finding it
  std::size_t adjusted = 0;            ///< points dropped or added at random to hit the count exactly
  double seconds = 0.0;
};

/// `count` points drawn uniformly without replacement (partial Fisher-Yates).
/// Throws Error(kInput) for an empty cloud or count outside [1, size].
BaselineSampling uniform_random_simplify(const Surfels& cloud, std::size_t count, const BaselineConfig& config);

/// Voxel-grid simplification: one point per occupied voxel (the input point
/// nearest the voxel's centroid), the voxel edge searched so that the voxel
/// count lands within target_tolerance_rel of `count`. Errors as above.
BaselineSampling voxel_grid_simplify(const Surfels& cloud, std::size_t count, const BaselineConfig& config);

/// Poisson-disk dart throwing: points in random order, each accepted when no
/// accepted point lies within the disk radius (Euclidean, metres); the radius
/// is searched so the maximal set is within tolerance of `count`, and the pass
/// stops at `count`. If the last pass falls short, the first `count` darts of
/// the pass closest above the count are taken instead (every pair keeps that
/// pass's radius); only when no pass reached the count is it topped up with
/// random points (`adjusted`). Errors as above.
BaselineSampling poisson_disk_simplify(const Surfels& cloud, std::size_t count, const BaselineConfig& config);

}  // namespace facestream
