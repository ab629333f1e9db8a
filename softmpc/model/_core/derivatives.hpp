// q̈ = M⁻¹ (τ − h) and its Jacobians ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ = M⁻¹ (softmpc/model/
// derivatives.py is the NumPy reference, docs/derivatives.md the derivation): the inverse
// dynamics ID = Jᵀ r(ξ, ξ̇, ξ̈) + D q̇ + K q differentiated through the mapping at the
// solution q̈, with Pinocchio's RNEA derivatives ∂r/∂ξ, ∂r/∂ξ̇ at ξ̈ = J q̈ + J̇ q̇ and B from
// the CRBA; ∂q̈/∂(q, q̇) = −M⁻¹ ∂ID/∂(q, q̇).
#pragma once

#include <algorithm>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "common.hpp"
#include "dynamics.hpp"
#include "pinocchio/algorithm/rnea-derivatives.hpp"

namespace softmpc::core {

class Derivatives {
 public:
  explicit Derivatives(const Dynamics& dynamics) {
    const int n = dynamics.n(), nxi = dynamics.layout().joints();
    full_jacobian_.setZero(nxi, n);
    dxi_dq_.setZero(nxi, n);
    ddxi_dq_.setZero(nxi, n);
    work_.setZero(nxi, n);
    ddxi_.setZero(nxi);
    rigid_mass_.setZero(nxi, nxi);
    rnea_dq_.setZero(nxi, nxi);
    rnea_dv_.setZero(nxi, nxi);
    rnea_da_.setZero(nxi, nxi);
    id_dq_.setZero(n, n);
    id_ddq_.setZero(n, n);
  }

  // q̈ into ddq and its Jacobians into d_q, d_dq, d_tau (n x n each); NaN out for a
  // non-finite input, as the NumPy reference. False if M is not positive definite.
  bool compute(Dynamics& dynamics, const double* q, const double* dq, const double* tau,
               double* ddq, Matrix& d_q, Matrix& d_dq, Matrix& d_tau) {
    const int n = dynamics.n();
    const auto finite = [n](const double* v) { return Eigen::Map<const Vector>(v, n).allFinite(); };
    if (!(finite(q) && finite(dq) && finite(tau))) {
      const double nan = std::numeric_limits<double>::quiet_NaN();
      std::fill_n(ddq, n, nan);
      d_q.setConstant(nan);
      d_dq.setConstant(nan);
      d_tau.setConstant(nan);
      return true;
    }
    dynamics.evaluate(q, dq);
    pinocchio::Data& data = dynamics.data();
    rigid_mass_ = data.M.selfadjointView<Eigen::Upper>();  // crba fills the upper triangle
    cholesky_.compute(dynamics.mass());
    if (cholesky_.info() != Eigen::Success || !dynamics.mass().allFinite()) return false;
    Eigen::Map<const Vector> tau_v(tau, n);
    Eigen::Map<Vector> ddq_v(ddq, n);
    ddq_v = cholesky_.solve(tau_v - dynamics.bias());
    CoordinateLayout& layout = dynamics.layout();
    layout.second_order(q, dq, ddq, dynamics.acc(), full_jacobian_, dxi_dq_, ddxi_dq_, ddxi_);
    rnea_dq_.setZero();
    rnea_dv_.setZero();
    rnea_da_.setZero();
    pinocchio::computeRNEADerivatives(dynamics.model(), data, dynamics.xi(), dynamics.dxi(),
                                      ddxi_, rnea_dq_, rnea_dv_, rnea_da_);
    // ∂ID/∂q = Jᵀ (∂r/∂ξ J + ∂r/∂ξ̇ ∂ξ̇/∂q + B ∂ξ̈/∂q) + ∂(Jᵀ r)/∂q + K,
    // ∂ID/∂q̇ = Jᵀ (∂r/∂ξ̇ J + 2 B ∂ξ̇/∂q) + D (∂ξ̇/∂q̇ = J, ∂ξ̈/∂q̇ = 2 ∂ξ̇/∂q).
    work_.noalias() = rnea_dq_ * full_jacobian_;
    work_.noalias() += rnea_dv_ * dxi_dq_;
    work_.noalias() += rigid_mass_ * ddxi_dq_;
    id_dq_.noalias() = full_jacobian_.transpose() * work_;
    work_.noalias() = rnea_dv_ * full_jacobian_;
    work_.noalias() += 2.0 * rigid_mass_ * dxi_dq_;
    id_ddq_.noalias() = full_jacobian_.transpose() * work_;
    layout.add_transpose_derivative(data.tau, id_dq_);
    const Vector &stiffness = dynamics.stiffness(), &damping = dynamics.damping();
    for (int a = 0; a < n; ++a) {
      id_dq_(a, a) += stiffness[a];
      id_ddq_(a, a) += damping[a];
    }
    d_tau = cholesky_.solve(Matrix::Identity(n, n));
    d_tau = 0.5 * (d_tau + d_tau.transpose()).eval();
    d_q = -cholesky_.solve(id_dq_);
    d_dq = -cholesky_.solve(id_ddq_);
    return true;
  }

 private:
  Eigen::LLT<Matrix> cholesky_;
  // ξ̈, the mapping's J, ∂ξ̇/∂q and ∂ξ̈/∂q (nξ x n), the full rigid B, the RNEA derivatives
  // and ∂ID/∂q, ∂ID/∂q̇.
  Vector ddxi_;
  Matrix full_jacobian_, dxi_dq_, ddxi_dq_, work_;
  Matrix rigid_mass_, rnea_dq_, rnea_dv_, rnea_da_, id_dq_, id_ddq_;
};

}  // namespace softmpc::core
