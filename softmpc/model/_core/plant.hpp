// The plant the period integrators advance: the dynamics driven by an actuator, state
// x = (q, q̇, z) with z the actuator's own state. Without an actuator (null) the input is the
// ideal torque, u = τ and x = (q, q̇). With one, u = (τ_rigid, u_soft): the rigid joints'
// torques as they come (softmpc.simulate has clipped them at their effort limits:
// Plant.limited) and the actuator's command of the segments, τ = (τ_rigid, τ_a(q_s, z, u_s))
// and ż = f_z(q_s, q̇_s, z, u_s) on the segments' coordinates q_s (softmpc.model.actuators.
// hybrid.HybridActuator is the reference). An arm with viscoelastic segments adds its Maxwell
// branches' deflections w after z (x = (q, q̇, z, w)), their torque τ_j = −k_j (q_c − w_j) on
// the branch's soft coordinate c and ẇ_j = (q_c − w_j) / τ_j (softmpc/model/viscoelastic.py,
// eqs. (V1)-(V2), is the reference). A planar arm alone (no rigid joints) may also touch fixed
// primitives: their generalized force Q (eq. (C4), _core/contact.hpp) joins τ before the
// forward dynamics, q̈ = M⁻¹ (τ + Q − h).
//
// jacobians() gives f = ẋ with A = ∂f/∂x and B = ∂f/∂u analytically (softmpc.model.plant.
// Plant.derivative_jacobians is the reference): ∂q̈/∂(q, q̇) at fixed τ and M⁻¹ from
// Derivatives::compute, the actuator's jacobians() and the branches' linear terms through
// the chain rule; for a plant without contacts and without a tip force (analytic()).
#pragma once

#include <algorithm>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "actuators.hpp"
#include "common.hpp"
#include "contact.hpp"
#include "derivatives.hpp"
#include "dynamics.hpp"

namespace softmpc::core {

// The Maxwell branches of an arm's segments: for each branch its soft coordinate (an index
// into the segments' coordinates), its spring k [N·m/rad] and its time constant τ [s].
class Viscoelastic {
 public:
  Viscoelastic(std::vector<int> coordinates, Vector stiffness, Vector time_constant)
      : coordinates_(std::move(coordinates)),
        stiffness_(std::move(stiffness)),
        rate_(time_constant.cwiseInverse()) {
    const auto m = static_cast<Eigen::Index>(coordinates_.size());
    if (m < 1) throw std::invalid_argument("a viscoelastic element needs at least one branch");
    if (stiffness_.size() != m || time_constant.size() != m)
      throw std::invalid_argument("stiffness and time_constant must have one entry per branch (" +
                                  std::to_string(m) + ")");
    for (Eigen::Index j = 0; j < m; ++j)
      if (!(stiffness_[j] > 0.0) || !(time_constant[j] > 0.0) || coordinates_[j] < 0)
        throw std::invalid_argument("branch " + std::to_string(j) +
                                    ": stiffness and time_constant must be > 0 and the "
                                    "coordinate >= 0");
  }

  int n_states() const { return static_cast<int>(coordinates_.size()); }
  int max_coordinate() const {
    return *std::max_element(coordinates_.begin(), coordinates_.end());
  }

  // τ += the branches' torques on the soft coordinates q (eq. (V1)).
  void add_torque(const double* q, const double* w, double* tau) const {
    for (int j = 0; j < n_states(); ++j) {
      const int c = coordinates_[j];
      tau[c] -= stiffness_[j] * (q[c] - w[j]);
    }
  }

  // ẇ into dw (eq. (V2)).
  void state_derivative(const double* q, const double* w, double* dw) const {
    for (int j = 0; j < n_states(); ++j) dw[j] = (q[coordinates_[j]] - w[j]) * rate_[j];
  }

  // The exact derivatives of eqs. (V1)-(V2), added into the blocks of a plant's A: the
  // torque's ∂τ/∂q (n_soft x n_soft, diagonal) and ∂τ/∂w (n_soft x m), ẇ's ∂ẇ/∂q (m x
  // n_soft) and ∂ẇ/∂w (m x m, diagonal); the blocks must start zero.
  void jacobians(Matrix& dtau_dq, Matrix& dtau_dw, Matrix& dw_dq, Matrix& dw_dw) const {
    for (int j = 0; j < n_states(); ++j) {
      const int c = coordinates_[j];
      dtau_dq(c, c) -= stiffness_[j];
      dtau_dw(c, j) += stiffness_[j];
      dw_dq(j, c) += rate_[j];
      dw_dw(j, j) -= rate_[j];
    }
  }

 private:
  std::vector<int> coordinates_;
  Vector stiffness_, rate_;
};

class Plant {
 public:
  explicit Plant(Dynamics& dynamics)
      : dynamics_(dynamics), n_(dynamics.n()), nr_(dynamics.layout().rigid()) {
    tau_.setZero(n_);
    ddq_.setZero(n_);
    for (Matrix* m : {&d_q_, &d_dq_, &m_inv_}) m->setZero(n_, n_);
  }

  Dynamics& dynamics() { return dynamics_; }
  int n() const { return n_; }

  // The plant driven by `actuator` (null: the ideal torque), with the segments' `branches`
  // (null: elastic segments) and the arm's `contacts` with fixed primitives (null: none; a
  // planar arm alone only). Every advance_* call sets them first (the pointers are not kept
  // between calls).
  void drive(ActuatorModel* actuator, const Viscoelastic* branches = nullptr,
             Contacts* contacts = nullptr) {
    const int soft = n_ - nr_;
    if (actuator != nullptr && actuator->n() != soft)
      throw std::invalid_argument("the actuator is for " + std::to_string(actuator->n()) +
                                  " segments, the arm has " + std::to_string(soft));
    if (branches != nullptr && branches->max_coordinate() >= soft)
      throw std::invalid_argument("a viscoelastic branch acts on coordinate " +
                                  std::to_string(branches->max_coordinate()) +
                                  ", the arm has " + std::to_string(soft));
    if (contacts != nullptr && (nr_ != 0 || contacts->n() != n_))
      throw std::invalid_argument(
          "the contacts are for a planar arm alone of " + std::to_string(contacts->n()) +
          " segments, the plant has " + std::to_string(nr_) + " rigid joints and " +
          std::to_string(soft) + " segment coordinates");
    actuator_ = actuator;
    branches_ = branches;
    contacts_ = contacts;
    za_ = actuator_ == nullptr ? 0 : actuator_->n_states();
  }

  // Size of the state x: 2n + the actuator's n_states() + one per viscoelastic branch.
  int state_size() const {
    return 2 * n_ + za_ + (branches_ == nullptr ? 0 : branches_->n_states());
  }

  // Size of the command u: n torques, or the rigid torques and the actuator's n_inputs().
  int input_size() const { return actuator_ == nullptr ? n_ : nr_ + actuator_->n_inputs(); }

  // ẋ = (q̇, q̈, ż) at x under the held command u (module comment); false if M(q) is not
  // positive definite.
  bool state_derivative(const Vector& x, const double* u, Vector& dx,
                        Shared shared = Shared::kNothing) {
    const double *q = x.data(), *dq = x.data() + n_;
    dx.head(n_) = x.segment(n_, n_);
    if (actuator_ == nullptr && branches_ == nullptr && contacts_ == nullptr)
      return dynamics_.forward(q, dq, u, dx.data() + n_, shared);
    const double* z = x.data() + 2 * n_;
    if (actuator_ == nullptr) {
      for (int a = 0; a < n_; ++a) tau_[a] = u[a];
    } else {
      for (int a = 0; a < nr_; ++a) tau_[a] = u[a];
      actuator_->torque(q + nr_, z, u + nr_, tau_.data() + nr_);
    }
    const double* w = z + za_;
    if (branches_ != nullptr) branches_->add_torque(q + nr_, w, tau_.data() + nr_);
    if (contacts_ != nullptr) contacts_->add_generalized_force(q, dq, tau_.data());
    if (!dynamics_.forward(q, dq, tau_.data(), dx.data() + n_, shared)) return false;
    if (actuator_ != nullptr)
      actuator_->state_derivative(q + nr_, dq + nr_, z, u + nr_, dx.data() + 2 * n_);
    if (branches_ != nullptr) branches_->state_derivative(q + nr_, w, dx.data() + 2 * n_ + za_);
    return true;
  }

  // M(q)⁻¹ = ∂q̈/∂τ of the last jacobians() (n x n).
  const Matrix& inverse_mass() const { return m_inv_; }

  // Whether jacobians() covers this plant: no contacts, no tip force set on the dynamics.
  bool analytic() const { return contacts_ == nullptr && !dynamics_.has_force(); }

  // f = ẋ at x under u (state_derivative()'s), A = ∂f/∂x (state_size() square) and, if B
  // is not null, B = ∂f/∂u (state_size() x input_size()); for an analytic() plant. With
  // s = the segments' coordinates (after the nr rigid ones) and M⁻¹ = ∂q̈/∂τ:
  //
  //   A = [[0, I, 0, 0],
  //        [∂q̈/∂q + M⁻¹_s (∂τ_a/∂q_s + ∂τ_w/∂q_s), ∂q̈/∂q̇, M⁻¹_s ∂τ_a/∂z, M⁻¹_s ∂τ_w/∂w],
  //        [∂ż/∂q_s, ∂ż/∂q̇_s, ∂ż/∂z, 0],
  //        [∂ẇ/∂q_s, 0, 0, ∂ẇ/∂w]]
  //   B = [[0, 0], [M⁻¹_r, M⁻¹_s ∂τ_a/∂u], [0, ∂ż/∂u], [0, 0]]
  //
  // (without an actuator B's q̈ rows are M⁻¹; ż depends on q_s and q̇_s for the valve-fed
  // chamber only). False if M(q) is not positive definite. A NaN state gives NaN f and A.
  bool jacobians(Derivatives& derivatives, const Vector& x, const double* u, Vector& f,
                 Matrix& A, Matrix* B = nullptr) {
    const int soft = n_ - nr_, nw = branches_ == nullptr ? 0 : branches_->n_states();
    const double *q = x.data(), *dq = q + n_, *z = q + 2 * n_, *w = z + za_;
    if (actuator_ == nullptr) {
      for (int a = 0; a < n_; ++a) tau_[a] = u[a];
    } else {
      for (int a = 0; a < nr_; ++a) tau_[a] = u[a];
      actuator_->torque(q + nr_, z, u + nr_, tau_.data() + nr_);
      actuator_->jacobians(q + nr_, dq + nr_, z, u + nr_, dtau_dq_, dtau_dz_, dtau_du_, dz_dq_,
                           dz_ddq_, dz_dz_, dz_du_);
    }
    if (branches_ != nullptr) branches_->add_torque(q + nr_, w, tau_.data() + nr_);
    if (!derivatives.compute(dynamics_, q, dq, tau_.data(), ddq_.data(), d_q_, d_dq_, m_inv_))
      return false;
    f.head(n_) = x.segment(n_, n_);
    f.segment(n_, n_) = ddq_;
    A.setZero();
    A.block(0, n_, n_, n_).setIdentity();
    A.block(n_, 0, n_, n_) = d_q_;
    A.block(n_, n_, n_, n_) = d_dq_;
    const auto m_inv_soft = m_inv_.rightCols(soft);
    if (actuator_ != nullptr) {
      actuator_->state_derivative(q + nr_, dq + nr_, z, u + nr_, f.data() + 2 * n_);
      A.block(n_, nr_, n_, soft) += m_inv_soft * dtau_dq_;
      A.block(n_, 2 * n_, n_, za_) = m_inv_soft * dtau_dz_;
      A.block(2 * n_, nr_, za_, soft) = dz_dq_;
      A.block(2 * n_, n_ + nr_, za_, soft) = dz_ddq_;
      A.block(2 * n_, 2 * n_, za_, za_) = dz_dz_.asDiagonal();
    }
    if (branches_ != nullptr) {
      const int ws = 2 * n_ + za_;
      branches_->state_derivative(q + nr_, w, f.data() + ws);
      branch_tau_q_.setZero(soft, soft);
      branch_tau_w_.setZero(soft, nw);
      auto dw_dq = A.block(ws, nr_, nw, soft);
      auto dw_dw = A.block(ws, ws, nw, nw);
      branch_dw_q_.setZero(nw, soft);
      branch_dw_w_.setZero(nw, nw);
      branches_->jacobians(branch_tau_q_, branch_tau_w_, branch_dw_q_, branch_dw_w_);
      dw_dq = branch_dw_q_;
      dw_dw = branch_dw_w_;
      A.block(n_, nr_, n_, soft) += m_inv_soft * branch_tau_q_;
      A.block(n_, ws, n_, nw) = m_inv_soft * branch_tau_w_;
    }
    if (B == nullptr) return true;
    B->setZero();
    if (actuator_ == nullptr) {
      B->block(n_, 0, n_, n_) = m_inv_;
      return true;
    }
    B->block(n_, 0, n_, nr_) = m_inv_.leftCols(nr_);
    B->block(n_, nr_, n_, actuator_->n_inputs()) = m_inv_soft * dtau_du_;
    B->block(2 * n_, nr_, za_, actuator_->n_inputs()) = dz_du_;
    return true;
  }

 private:
  Dynamics& dynamics_;
  int n_, nr_;
  Vector tau_;
  ActuatorModel* actuator_ = nullptr;  // the plant's actuator (drive()), or the ideal torque
  const Viscoelastic* branches_ = nullptr;  // the segments' Maxwell branches (drive()), or none
  Contacts* contacts_ = nullptr;            // the arm's contacts (drive()), or none
  int za_ = 0;                              // the actuator's n_states()
  // jacobians()' work: q̈, ∂q̈/∂q, ∂q̈/∂q̇, M⁻¹, the actuator's and the branches' derivatives.
  Vector ddq_, dz_dz_;
  Matrix dtau_dq_;
  Matrix d_q_, d_dq_, m_inv_, dtau_dz_, dtau_du_, dz_dq_, dz_ddq_, dz_du_;
  Matrix branch_tau_q_, branch_tau_w_, branch_dw_q_, branch_dw_w_;
};

}  // namespace softmpc::core
