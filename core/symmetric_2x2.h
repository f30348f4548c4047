#pragma once
// Eigenvalues of a symmetric 2x2 block [a b; b c] in closed form, for the covariance code that needs them each step
// (the RLS's bounded covariance, the target tracks' ground-plane spread) without an eigen-solver.
#include <cmath>

namespace encircle {

struct SymmetricEigenvalues2 {
  double high, low;  ///< high >= low
};

inline SymmetricEigenvalues2 symmetric_eigenvalues(double a, double b, double c) {
  const double mean = 0.5 * (a + c), half_gap = std::sqrt(0.25 * (a - c) * (a - c) + b * b);
  return {mean + half_gap, mean - half_gap};
}

}  // namespace encircle
