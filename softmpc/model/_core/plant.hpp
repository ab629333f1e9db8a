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

 private:
  std::vector<int> coordinates_;
  Vector stiffness_, rate_;
};

class Plant {
 public:
  explicit Plant(Dynamics& dynamics)
      : dynamics_(dynamics), n_(dynamics.n()), nr_(dynamics.layout().rigid()) {
    tau_.setZero(n_);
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

 private:
  Dynamics& dynamics_;
  int n_, nr_;
  Vector tau_;
  ActuatorModel* actuator_ = nullptr;  // the plant's actuator (drive()), or the ideal torque
  const Viscoelastic* branches_ = nullptr;  // the segments' Maxwell branches (drive()), or none
  Contacts* contacts_ = nullptr;            // the arm's contacts (drive()), or none
  int za_ = 0;                              // the actuator's n_states()
};

}  // namespace softmpc::core
