// The plant effects both compiled plants apply, written once: the joints' friction (rbfcontrol/sim/friction.py's
// Friction.torque: coulomb_viscous or Gaz et al.'s sigmoid) and the wall's push (eq. 25: K_e δ inside the wall,
// rbfcontrol/control/environment.py's Wall.push_n). Included by plant_step.cpp (Pinocchio) and mujoco_step.cpp
// (MuJoCo), in the Python plants' order of operations.
#pragma once
#include <cmath>

namespace rbf_effects {

// τ_f(w) [N m] of one joint at the rate w [rad/s]: model 1 is b w + f_c tanh(w / v), model 2 is
// b w + φ1/(1 + e^(−φ2 (w + φ3))) − φ1/(1 + e^(−φ2 φ3)); the six parameters as Friction.rows holds them.
inline double joint_friction(int model, double b, double coulomb, double velocity, double phi1, double phi2,
                             double phi3, double w) {
  if (model == 1) return b * w + coulomb * std::tanh(w / velocity);
  return b * w + phi1 / (1.0 + std::exp(-phi2 * (w + phi3))) - phi1 / (1.0 + std::exp(-phi2 * phi3));
}

// K_e δ [N] of eq. (25) at the tip (δ = n · tip − p), 0 outside the wall.
inline double wall_push(const double * normal, double position, double stiffness, const double * tip) {
  const double depth = normal[0] * tip[0] + normal[1] * tip[1] + normal[2] * tip[2] - position;
  return depth > 0.0 ? stiffness * depth : 0.0;
}

}  // namespace rbf_effects
