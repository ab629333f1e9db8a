// The plant the period integrators advance: the dynamics driven by an actuator, state
// x = (q, q̇, z) with z the actuator's own state. Without an actuator (null) the input is the
// ideal torque, u = τ and x = (q, q̇). With one, u = (τ_rigid, u_soft): the rigid joints'
// torques as they come (softmpc.simulate has clipped them at their effort limits:
// Plant.limited) and the actuator's command of the segments, τ = (τ_rigid, τ_a(q_s, z, u_s))
// and ż = f_z(q_s, q̇_s, z, u_s) on the segments' coordinates q_s (softmpc.model.actuators.
// hybrid.HybridActuator is the reference).
#pragma once

#include <stdexcept>
#include <string>

#include <Eigen/Core>

#include "actuators.hpp"
#include "common.hpp"
#include "dynamics.hpp"

namespace softmpc::core {

class Plant {
 public:
  explicit Plant(Dynamics& dynamics)
      : dynamics_(dynamics), n_(dynamics.n()), nr_(dynamics.layout().rigid()) {
    tau_.setZero(n_);
  }

  Dynamics& dynamics() { return dynamics_; }
  int n() const { return n_; }

  // The plant driven by `actuator` (null: the ideal torque). Every advance_* call sets it
  // first (the pointer is not kept between calls).
  void drive(ActuatorModel* actuator) {
    const int soft = n_ - nr_;
    if (actuator != nullptr && actuator->n() != soft)
      throw std::invalid_argument("the actuator is for " + std::to_string(actuator->n()) +
                                  " segments, the arm has " + std::to_string(soft));
    actuator_ = actuator;
  }

  // Size of the state x: 2n + the actuator's n_states().
  int state_size() const { return 2 * n_ + (actuator_ == nullptr ? 0 : actuator_->n_states()); }

  // Size of the command u: n torques, or the rigid torques and the actuator's n_inputs().
  int input_size() const { return actuator_ == nullptr ? n_ : nr_ + actuator_->n_inputs(); }

  // ẋ = (q̇, q̈, ż) at x under the held command u (module comment); false if M(q) is not
  // positive definite.
  bool state_derivative(const Vector& x, const double* u, Vector& dx,
                        Shared shared = Shared::kNothing) {
    const double *q = x.data(), *dq = x.data() + n_;
    dx.head(n_) = x.segment(n_, n_);
    if (actuator_ == nullptr) return dynamics_.forward(q, dq, u, dx.data() + n_, shared);
    const double* z = x.data() + 2 * n_;
    for (int a = 0; a < nr_; ++a) tau_[a] = u[a];
    actuator_->torque(q + nr_, z, u + nr_, tau_.data() + nr_);
    if (!dynamics_.forward(q, dq, tau_.data(), dx.data() + n_, shared)) return false;
    actuator_->state_derivative(q + nr_, dq + nr_, z, u + nr_, dx.data() + 2 * n_);
    return true;
  }

 private:
  Dynamics& dynamics_;
  int n_, nr_;
  Vector tau_;
  ActuatorModel* actuator_ = nullptr;  // the plant's actuator (drive()), or the ideal torque
};

}  // namespace softmpc::core
