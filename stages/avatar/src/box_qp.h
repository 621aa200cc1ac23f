// Small dense linear algebra for the expression fitter: a Cholesky solve and
// an exact solver for box-constrained convex quadratic programs.
//
// Primal active-set method for bound constraints (Nocedal & Wright,
// Numerical Optimization, 2nd ed., §16.5, specialised to bounds as in
// Bertsekas, Nonlinear Programming, §2.3): the working set holds the
// variables fixed at a bound; each iteration minimises the quadratic over the
// free variables (one Cholesky solve), steps towards that minimiser as far as
// the bounds allow (a blocking variable joins the working set) and, at a
// subspace minimiser, releases every fixed variable whose Lagrange multiplier
// is negative. The objective decreases strictly between working sets, so the
// method ends in finitely many steps at the exact minimiser (to rounding).
// Sizes here are tens of variables, so plain O(n³) dense code is the right tool.
#pragma once

#include <span>
#include <vector>

namespace facestream::avatar_detail {

/// Solves A·x = b in place for a symmetric positive definite n × n matrix
/// (row-major, only the lower triangle is read; it is overwritten by the
/// Cholesky factor). `b` becomes x. Returns false, leaving garbage, if A is
/// not numerically positive definite.
bool cholesky_solve(std::span<double> a, std::span<double> b, int n);

struct BoxQpResult {
  int iterations = 0;              ///< active-set iterations (one Cholesky solve each)
  bool optimal = false;            ///< KKT conditions hold within the tolerance
  bool positive_definite = true;   ///< false: a free block of H could not be factorised; x is the last feasible iterate
};

/// Minimises q(x) = ½·xᵀHx − bᵀx subject to lo ≤ x ≤ hi.
/// Returns the iteration count, whether the KKT conditions hold and whether
/// every Cholesky factorisation succeeded; x always ends inside the box.
///  h: n × n row-major, symmetric positive definite (callers add a ridge).
///  b, lo, hi: n values; lo may be −∞ and hi +∞ (an unbounded variable), lo ≤ hi.
///  x: in, the starting point (clamped into the box; variables that start on a
///     bound start in the working set, so a good warm start saves solves);
///     out, the minimiser.
///  max_iterations: safety cap against cycling from rounding; 10·n + 10 is
///     far more than a well-posed problem needs.
BoxQpResult solve_box_qp(std::span<const double> h, std::span<const double> b, std::span<const double> lo,
                         std::span<const double> hi, std::span<double> x, int max_iterations);

}  // namespace facestream::avatar_detail
