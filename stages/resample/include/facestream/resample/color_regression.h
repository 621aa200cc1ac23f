// Robust colour regression at resampled positions (Kim et al., ETRI J. 2012,
// eq. 5): a mean shift in colour with the spatial centre held fixed.
//
// For a kept sample q with kernel coordinates x_q = [p_q / (sigma_p w_q),
// n_q / sigma_n, c / sigma_c], iterate
//     c <- sum_i c_i k(x_q(c), x_i) / sum_i k(x_q(c), x_i)
// over the input points i near q, starting from sigma_c = infinity (position
// and normal weights only: a plain kernel average), until the colour moves by
// less than tolerance_rgb. Each step moves towards the dominant local colour
// mode, so colour edges (lip line, brows) keep their contrast instead of being
// averaged away, as RIMLS's refitting passes down-weight normal outliers.
//
// YAML: the `resample.color_regression` block of configs/resample.yaml; the
// bandwidths come from the sampler (resample.spectral) and its sigma_p result.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <glm/vec3.hpp>
#include <glm/gtc/type_precision.hpp>

#include "facestream/core/config.h"
#include "facestream/core/progress.h"
#include "facestream/geometry/surfels.h"

namespace facestream {

/// The `resample.color_regression` block.
struct ColorRegressionConfig {
  /// Neighbourhood radius in kernel units of the position and normal terms
  /// (|x - y| with the colour term left out), in [1, 8]. Input points farther
  /// away weigh less than exp(-radius^2) (0.2 % at 2.5).
  float radius = 2.5f;
  /// Stop when no channel moves by more than this (sRGB units on [0, 1]), > 0.
  float tolerance_rgb = 1e-4f;
  /// Hard cap on mean-shift steps per sample (>= 1).
  std::uint32_t max_iterations = 20;

  static ColorRegressionConfig from_config(const ConfigNode& node);
};

/// The kernel the regression shares with the sampler.
struct KernelBandwidths {
  float sigma_p_mm = 1.0f;    ///< positional bandwidth (millimetres, > 0): the sampler's result
  float sigma_n = 0.5f;       ///< unitless; <= 0 disables the normal term
  float sigma_c_rgb = 0.15f;  ///< sRGB units on [0, 1]; <= 0 means sigma_c = infinity (no robustness)
};

struct ColorRegression {
  std::vector<glm::vec3> colors;     ///< one per sample, sRGB on [0, 1]
  double mean_iterations = 0.0;      ///< mean-shift steps per sample (0 when sigma_c = infinity)
  std::size_t not_converged = 0;     ///< samples that hit max_iterations
  double seconds = 0.0;
};

/// Colour at every sample of `cloud` (input indices `samples`, each < size)
/// by eq. 5. `cloud` must have colours (Error(kInput) otherwise); normals and
/// weights are used when present. Parallel and deterministic.
/// Returns one colour per entry of `samples`, in the same order.
ColorRegression regress_colors(const Surfels& cloud, std::span<const std::uint32_t> samples,
                               const KernelBandwidths& kernel, const ColorRegressionConfig& config,
                               const ProgressFn& progress = {});

/// Colour at every point of `points` by eq. 5, for samples that are not
/// input points (positions: surface). Each point's kernel uses its own
/// position, normal (when both clouds have normals) and weight (absent
/// means 1). A point with no input point inside its kernel gets its nearest
/// input point's colour. `cloud` must have colours (Error(kInput)
/// otherwise), and `points` finite positions and weights in (0, 1].
/// Returns one colour per point, in order.
ColorRegression regress_colors(const Surfels& cloud, const Surfels& points, const KernelBandwidths& kernel,
                               const ColorRegressionConfig& config, const ProgressFn& progress = {});

/// Rounds [0, 1] sRGB colours to 8 bits (clamped).
std::vector<glm::u8vec3> to_srgb8(std::span<const glm::vec3> colors);

}  // namespace facestream
