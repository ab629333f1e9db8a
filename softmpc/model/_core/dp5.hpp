// advance_dp5: a whole control period of fixed Dormand-Prince 5 substeps with a held input
// (softmpc/sim/integrators/dp5.py's tableau, its NumPy path), with the divergence check of
// softmpc.sim.integrators.base.check_state after every substep.
#pragma once

#include <utility>

#include <Eigen/Core>

#include "common.hpp"
#include "plant.hpp"

namespace softmpc::core {

// The Dormand-Prince 5(4) tableau, fifth-order solution (softmpc/sim/integrators/dp5.py).
constexpr double kA21 = 1.0 / 5.0;
constexpr double kA31 = 3.0 / 40.0, kA32 = 9.0 / 40.0;
constexpr double kA41 = 44.0 / 45.0, kA42 = -56.0 / 15.0, kA43 = 32.0 / 9.0;
constexpr double kA51 = 19372.0 / 6561.0, kA52 = -25360.0 / 2187.0, kA53 = 64448.0 / 6561.0,
                 kA54 = -212.0 / 729.0;
constexpr double kA61 = 9017.0 / 3168.0, kA62 = -355.0 / 33.0, kA63 = 46732.0 / 5247.0,
                 kA64 = 49.0 / 176.0, kA65 = -5103.0 / 18656.0;
constexpr double kB1 = 35.0 / 384.0, kB3 = 500.0 / 1113.0, kB4 = 125.0 / 192.0,
                 kB5 = -2187.0 / 6784.0, kB6 = 11.0 / 84.0;

class Dp5 {
 public:
  // `substeps` fixed DP5 steps of size h from x (in place) with the command u held.
  // `forces`: null, or the tip force [N] at each stage (layout().space() values: (f_x, f_y)
  // or (f_x, f_y, f_z)), 6 per substep in order (space * 6 * substeps values). Returns (status, index of the failing substep or -1); on
  // failure x holds the state of the failure: the state after the substep for kOutOfRange,
  // before it for kNotPositiveDefinite.
  std::pair<int, int> advance(Plant& plant, double* state, const double* u, double h,
                              int substeps, double q_bound, double dq_bound,
                              const double* forces = nullptr) {
    const int d = plant.state_size();
    if (stage_[0].size() != d)
      for (Vector& v : stage_) v.setZero(d);
    Eigen::Map<Vector> x(state, d);
    Vector& y = stage_[6];
    auto& k = stage_;
    Dynamics& dynamics = plant.dynamics();
    const int space = dynamics.layout().space();
    const auto stage = [&](int j, int i, const Vector& at, Vector& dx) {
      dynamics.set_force(forces == nullptr ? nullptr : forces + space * (6 * j + i));
      const bool ok = plant.state_derivative(at, u, dx);
      dynamics.set_force(nullptr);
      return ok;
    };
    const int n = plant.n();
    for (int j = 0; j < substeps; ++j) {
      bool ok = stage(j, 0, x, k[0]);
      y = x + (h * kA21) * k[0];
      ok = ok && stage(j, 1, y, k[1]);
      y = x + h * (kA31 * k[0] + kA32 * k[1]);
      ok = ok && stage(j, 2, y, k[2]);
      y = x + h * (kA41 * k[0] + kA42 * k[1] + kA43 * k[2]);
      ok = ok && stage(j, 3, y, k[3]);
      y = x + h * (kA51 * k[0] + kA52 * k[1] + kA53 * k[2] + kA54 * k[3]);
      ok = ok && stage(j, 4, y, k[4]);
      y = x + h * (kA61 * k[0] + kA62 * k[1] + kA63 * k[2] + kA64 * k[3] + kA65 * k[4]);
      ok = ok && stage(j, 5, y, k[5]);
      if (!ok) return {kNotPositiveDefinite, j};
      x += h * (kB1 * k[0] + kB3 * k[2] + kB4 * k[3] + kB5 * k[4] + kB6 * k[5]);
      if (!in_range(x, n, q_bound, dq_bound)) return {kOutOfRange, j};
    }
    return {kOk, -1};
  }

 private:
  Vector stage_[7];
};

}  // namespace softmpc::core
