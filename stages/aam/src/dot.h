// Internal to facestream_aam: the dot products and sums of the fitting loop.
#pragma once

#include <cstddef>

namespace facestream::aam_detail {

/// Σ a[i]·b[i] over i < n, accumulated in `Acc` (float or double).
/// Eight independent partial sums, added pairwise at the end: without
/// -ffast-math the compiler may not reorder a single running sum, so the
/// plain loop runs one add per FP-add latency (~4 cycles per element); this
/// form vectorises and measured ~2× faster fits. The result differs from the
/// sequential sum only by rounding, and is the same on every run.
template <typename Acc = float>
inline Acc dot(const float* a, const float* b, std::size_t n) {
  Acc s[8] = {};
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int l = 0; l < 8; ++l) s[l] += static_cast<Acc>(a[i + l]) * static_cast<Acc>(b[i + l]);
  for (int l = 0; i < n; ++i, ++l) s[l] += static_cast<Acc>(a[i]) * static_cast<Acc>(b[i]);
  return ((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7]));
}

/// Σ a[i] over i < n in `Acc`, with the same eight partial sums as dot().
template <typename Acc = float>
inline Acc sum(const float* a, std::size_t n) {
  Acc s[8] = {};
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int l = 0; l < 8; ++l) s[l] += static_cast<Acc>(a[i + l]);
  for (int l = 0; i < n; ++i, ++l) s[l] += static_cast<Acc>(a[i]);
  return ((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7]));
}

}  // namespace facestream::aam_detail
