// The bounded QP solver under the expression fitter (stages/avatar/src/box_qp.h),
// checked against brute force: a convex QP's minimiser is the best feasible
// point among the 3ⁿ "each variable free, at its lower or at its upper bound"
// subproblems, so for n = 6 every candidate can be tried.
#include "box_qp.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace facestream::avatar_detail {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double objective(const std::vector<double>& h, const std::vector<double>& b, const std::vector<double>& x) {
  const std::size_t n = x.size();
  double q = 0;
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j) q += 0.5 * x[i] * h[i * n + j] * x[j];
    q -= b[i] * x[i];
  }
  return q;
}

/// min over all active patterns of the equality-constrained minimiser, if feasible.
std::vector<double> brute_force(const std::vector<double>& h, const std::vector<double>& b,
                                const std::vector<double>& lo, const std::vector<double>& hi) {
  const int n = static_cast<int>(b.size());
  int patterns = 1;
  for (int i = 0; i < n; ++i) patterns *= 3;
  std::vector<double> best;
  double best_q = kInf;
  for (int code = 0; code < patterns; ++code) {
    std::vector<double> x(n, 0.0);
    std::vector<int> free;
    bool valid = true;
    for (int i = 0, c = code; i < n; ++i, c /= 3) {
      if (c % 3 == 0) free.push_back(i);
      else if (c % 3 == 1) valid = valid && std::isfinite(lo[i]), x[i] = lo[i];
      else valid = valid && std::isfinite(hi[i]), x[i] = hi[i];
    }
    if (!valid) continue;
    const int m = static_cast<int>(free.size());
    std::vector<double> a(m * m), r(m);
    for (int p = 0; p < m; ++p) {
      r[p] = b[free[p]];
      for (int j = 0; j < n; ++j)
        if (std::find(free.begin(), free.end(), j) == free.end()) r[p] -= h[free[p] * n + j] * x[j];
      for (int q = 0; q < m; ++q) a[p * m + q] = h[free[p] * n + free[q]];
    }
    if (!cholesky_solve(a, r, m)) {
      ADD_FAILURE() << "free block not positive definite";
      return {};
    }
    for (int p = 0; p < m; ++p) x[free[p]] = r[p];
    for (int i = 0; i < n; ++i) valid = valid && x[i] >= lo[i] - 1e-12 && x[i] <= hi[i] + 1e-12;
    if (valid && objective(h, b, x) < best_q) {
      best_q = objective(h, b, x);
      best = x;
    }
  }
  return best;
}

// (1) On 300 random 6-variable problems (SPD, bounds a mix of [0, 1],
// [0, ∞) and unbounded), the active-set solution equals brute force, from a
// cold start and from a random warm start.
TEST(BoxQp, MatchesBruteForce) {
  std::mt19937 rng(1);
  std::normal_distribution<double> normal(0, 1);
  std::uniform_int_distribution<int> kind(0, 2);
  std::uniform_real_distribution<double> start(-1, 2);
  const int n = 6;
  int at_bound = 0;
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<double> g(n * n), h(n * n, 0.0), b(n), lo(n), hi(n);
    for (auto& v : g) v = normal(rng);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        for (int k = 0; k < n; ++k) h[i * n + j] += g[k * n + i] * g[k * n + j];
        if (i == j) h[i * n + j] += 0.05;
      }
    for (int i = 0; i < n; ++i) {
      b[i] = 2 * normal(rng);
      const int k = kind(rng);
      lo[i] = k == 2 ? -kInf : 0.0;
      hi[i] = k == 0 ? 1.0 : kInf;
    }
    const std::vector<double> expected = brute_force(h, b, lo, hi);
    ASSERT_EQ(expected.size(), static_cast<std::size_t>(n));
    for (int warm = 0; warm < 2; ++warm) {
      std::vector<double> x(n, 0.0);
      if (warm == 1)
        for (auto& v : x) v = start(rng);
      const BoxQpResult result = solve_box_qp(h, b, lo, hi, x, 10 * n + 10);
      EXPECT_TRUE(result.optimal) << "trial " << trial;
      EXPECT_TRUE(result.positive_definite);
      for (int i = 0; i < n; ++i) {
        EXPECT_NEAR(x[i], expected[i], 1e-9) << "trial " << trial << " variable " << i;
        EXPECT_GE(x[i], lo[i]);
        EXPECT_LE(x[i], hi[i]);
        at_bound += warm == 0 && (x[i] == lo[i] || x[i] == hi[i]);
      }
    }
  }
  EXPECT_GT(at_bound, 300);  // the bounds were really exercised
}

// (2) A matrix that is not positive definite is reported, not crashed on.
TEST(BoxQp, ReportsAnIndefiniteHessian) {
  const std::vector<double> h = {1, 2, 2, 1}, b = {1, 1}, lo = {-kInf, -kInf}, hi = {kInf, kInf};
  std::vector<double> x = {0, 0};
  EXPECT_FALSE(solve_box_qp(h, b, lo, hi, x, 10).positive_definite);
}

}  // namespace
}  // namespace facestream::avatar_detail
