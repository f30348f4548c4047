#pragma once
// Position outputs (8)-(9) and the displacement output that feeds the FWNN (ALGORITHM.md §2.3).
#include "core/types.h"

namespace encircle {

/// psi_j(k) = p12^T s_j, computed from ranges only (8).
inline double target_output(const Vec3& x1, const Vec3& x2, double l1j, double l2j) {
  return -0.5 * (l1j * l1j - l2j * l2j - x1.squaredNorm() + x2.squaredNorm());  // (8)
}

/// The paper's dpsi(k-1) = psi(k) - psi(k-1) ~ p12^T h.
inline double displacement_output_raw(double psi, double psi_prev) { return psi - psi_prev; }

/// Decision (motion compensation): psi(k) - psi(k-1) also contains (p12(k) - p12(k-1))^T C(k), the agents'
/// own rotation times the centre's distance from the origin, which is not small while they circle. Remove it
/// with the best available C(k), the prediction C_hat(k-1) + h_hat(k-1).
inline double displacement_output_compensated(double psi, double psi_prev, const Vec3& p12, const Vec3& p12_prev,
                                              const Vec3& center_prediction) {
  return psi - psi_prev - (p12 - p12_prev).dot(center_prediction);
}

}  // namespace encircle
