#include "box_qp.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace facestream::avatar_detail {

bool cholesky_solve(std::span<double> a, std::span<double> b, int n) {
  // A = L·Lᵀ, L stored in the lower triangle of `a`.
  for (int j = 0; j < n; ++j) {
    double d = a[j * n + j];
    for (int k = 0; k < j; ++k) d -= a[j * n + k] * a[j * n + k];
    if (!(d > 0.0)) return false;
    const double l_jj = std::sqrt(d);
    a[j * n + j] = l_jj;
    for (int i = j + 1; i < n; ++i) {
      double s = a[i * n + j];
      for (int k = 0; k < j; ++k) s -= a[i * n + k] * a[j * n + k];
      a[i * n + j] = s / l_jj;
    }
  }
  for (int i = 0; i < n; ++i) {  // L·y = b
    double s = b[i];
    for (int k = 0; k < i; ++k) s -= a[i * n + k] * b[k];
    b[i] = s / a[i * n + i];
  }
  for (int i = n - 1; i >= 0; --i) {  // Lᵀ·x = y
    double s = b[i];
    for (int k = i + 1; k < n; ++k) s -= a[k * n + i] * b[k];
    b[i] = s / a[i * n + i];
  }
  return true;
}

BoxQpResult solve_box_qp(std::span<const double> h, std::span<const double> b, std::span<const double> lo,
                         std::span<const double> hi, std::span<double> x, int max_iterations) {
  const int n = static_cast<int>(b.size());
  enum class State : unsigned char { kFree, kLower, kUpper };
  std::vector<State> state(n, State::kFree);
  double scale = 0.0;
  for (int i = 0; i < n; ++i) {
    x[i] = std::clamp(x[i], lo[i], hi[i]);
    if (x[i] == lo[i]) state[i] = State::kLower;
    else if (x[i] == hi[i]) state[i] = State::kUpper;
    scale = std::max({scale, std::abs(b[i]), std::abs(h[i * n + i])});
  }
  // Multipliers within rounding of zero count as non-negative: without this a
  // variable sitting exactly where the unconstrained optimum touches its
  // bound could be released and re-blocked forever.
  const double multiplier_tolerance = 1e-12 * std::max(scale, std::numeric_limits<double>::min());

  std::vector<double> g(n), a, p;
  std::vector<int> free;
  const auto gradient = [&] {  // g = H·x − b
    for (int i = 0; i < n; ++i) {
      double s = -b[i];
      for (int j = 0; j < n; ++j) s += h[i * n + j] * x[j];
      g[i] = s;
    }
  };

  BoxQpResult result;
  for (int it = 1; it <= max_iterations; ++it) {
    result.iterations = it;
    free.clear();
    for (int i = 0; i < n; ++i)
      if (state[i] == State::kFree) free.push_back(i);
    const int m = static_cast<int>(free.size());
    if (m > 0) {
      // Newton step on the free variables: p_F = −H_FF⁻¹·g_F.
      gradient();
      a.resize(static_cast<std::size_t>(m) * m);
      p.resize(m);
      for (int r = 0; r < m; ++r) {
        for (int c = 0; c <= r; ++c) a[r * m + c] = h[free[r] * n + free[c]];
        p[r] = -g[free[r]];
      }
      if (!cholesky_solve(a, p, m)) {
        result.positive_definite = false;
        return result;
      }
      double alpha = 1.0;
      int blocking = -1;
      for (int r = 0; r < m; ++r) {
        const int i = free[r];
        double limit = std::numeric_limits<double>::infinity();
        if (p[r] < 0.0 && std::isfinite(lo[i])) limit = (lo[i] - x[i]) / p[r];
        if (p[r] > 0.0 && std::isfinite(hi[i])) limit = (hi[i] - x[i]) / p[r];
        if (limit < alpha) {
          alpha = std::max(limit, 0.0);
          blocking = r;
        }
      }
      for (int r = 0; r < m; ++r) x[free[r]] = std::clamp(x[free[r]] + alpha * p[r], lo[free[r]], hi[free[r]]);
      if (blocking >= 0) {
        const int i = free[blocking];
        const bool lower = p[blocking] < 0.0;
        x[i] = lower ? lo[i] : hi[i];
        state[i] = lower ? State::kLower : State::kUpper;
        continue;  // not yet at the subspace minimiser
      }
    }
    // At the minimiser over the free variables: a fixed variable whose
    // multiplier is negative (the gradient points into the box) is released.
    gradient();
    bool released = false;
    for (int i = 0; i < n; ++i) {
      if (state[i] == State::kFree || lo[i] == hi[i]) continue;
      const double multiplier = state[i] == State::kLower ? g[i] : -g[i];
      if (multiplier < -multiplier_tolerance) {
        state[i] = State::kFree;
        released = true;
      }
    }
    if (!released) {
      result.optimal = true;
      return result;
    }
  }
  return result;
}

}  // namespace facestream::avatar_detail
