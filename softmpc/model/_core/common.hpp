// What every part of the compiled core shares: its numeric types, the period integrators'
// status codes and the divergence check (softmpc/model/_dynamics_core.cpp binds them).
#pragma once

#include <cmath>
#include <complex>

#include <Eigen/Core>

namespace softmpc::core {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using Complex = std::complex<double>;
using ComplexMatrix = Eigen::MatrixXcd;
using ComplexVector = Eigen::VectorXcd;

// Status codes of the period integrators (softmpc.model.backends.PeriodStatus mirrors them;
// the integrators turn them into SimulationDiverged).
constexpr int kOk = 0;
constexpr int kOutOfRange = 1;           // non-finite state, or |q| or |q̇| beyond the bounds
constexpr int kNotPositiveDefinite = 2;  // M(q) not positive definite at a stage
constexpr int kAboveTolerance = 3;  // advance_exprb43: still above tolerance at max substeps

// |x_i| <= bound for every entry (false for NaN, unlike a maxCoeff that may skip it).
inline bool all_within(const Eigen::Ref<const Vector>& x, double bound) {
  for (Eigen::Index i = 0; i < x.size(); ++i)
    if (!(std::abs(x[i]) <= bound)) return false;
  return true;
}

// The divergence check of both period integrators (softmpc.sim.integrators.base.check_state):
// x = (q, q̇, z), q and q̇ with n entries each, is finite with every |q_i| <= q_bound and
// |q̇_i| <= dq_bound.
inline bool in_range(const Eigen::Ref<const Vector>& x, Eigen::Index n, double q_bound,
                     double dq_bound) {
  return all_within(x.head(n), q_bound) && all_within(x.segment(n, n), dq_bound) &&
         x.tail(x.size() - 2 * n).allFinite();
}

}  // namespace softmpc::core
