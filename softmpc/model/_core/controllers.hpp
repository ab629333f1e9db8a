// The control laws of softmpc/controllers/ in the core: the paper's analytic MPC
// (analytic_mpc.py, eqs. (6)-(29)), the PID of Table II (pid.py) and computed torque
// (computed_torque.py), each the same arithmetic as its Python class, which stays the
// reference (tests/controllers/test_compiled_laws.py compares them step by step). A law is
// stepped with the state (q, q̇) and its row of reference samples (what the Python class
// samples of the reference at that step, ControlLaw::reference_width() values) and returns
// τ [N·m] and the objective it minimised; the closed loop (_core/closed_loop.hpp) steps it
// once per control period between the period integrator's advances.
#pragma once

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "common.hpp"
#include "dynamics.hpp"

namespace softmpc::core {

// Status codes of ControlLaw::step (the Python classes then take their NumPy path, which
// raises the reference's error).
constexpr int kLawOk = 0;
constexpr int kLawNotPositiveDefinite = 1;  // M(q) or the MPC's Hessian P' is not
constexpr int kLawNotFinite = 2;            // τ or the objective is not finite

class ControlLaw {
 public:
  virtual ~ControlLaw() = default;
  virtual int n() const = 0;
  // Reference values a step reads (see each law).
  virtual int reference_width() const = 0;
  // Whether the law reports an objective (the MPC; PID and computed torque minimise nothing).
  virtual bool has_objective() const { return false; }
  // τ(q, q̇, reference row) into tau (n) and the objective into *objective; kLawOk or why not
  // (then the law's state is unchanged).
  virtual int step(const double* q, const double* dq, const double* reference, double* tau,
                   double* objective) = 0;
  virtual void reset() {}
};

// The paper's MPC (analytic_mpc.py): with 𝕄 = blockdiag(M, …, M) (m blocks),
//   P' = Δt⁴ AᵀWA + 𝕄 R 𝕄,   d = Q_d − (I_a q + I_b q̇),
//   a = P'⁻¹ (Δt² AᵀW d − 𝕄 (R (1_m ⊗ I_n)) h),   T* = (a_j M + h)_j,   τ = T*₀,
//   J = ‖Ψ_q Δt² A a − Ψ_q d‖² + ‖Ψ_τ T*‖²   (objective (16)).
// The reference row is Q_d = q_d(t + jΔt), j = 1..p, p n values.
class AnalyticMpcLaw : public ControlLaw {
 public:
  // step_times: jΔt, j = 1..p [s]; tracking_hessian Δt⁴ AᵀWA (mn, mn); tracking_gain
  // Δt² AᵀW (mn, pn); input_hessian R (mn, mn); input_bias R (1_m ⊗ I_n) (mn, n);
  // psi_q_acc Ψ_q Δt² A (pn, mn); psi_q (pn, pn); psi_tau (mn, mn).
  AnalyticMpcLaw(Dynamics& dynamics, Vector step_times, Matrix tracking_hessian,
                 Matrix tracking_gain, Matrix input_hessian, Matrix input_bias,
                 Matrix psi_q_acc, Matrix psi_q, Matrix psi_tau)
      : dynamics_(&dynamics),
        n_(dynamics.n()),
        p_(static_cast<int>(step_times.size())),
        m_(static_cast<int>(input_bias.rows()) / std::max(dynamics.n(), 1)),
        step_times_(std::move(step_times)),
        tracking_hessian_(std::move(tracking_hessian)),
        tracking_gain_(std::move(tracking_gain)),
        input_hessian_(std::move(input_hessian)),
        input_bias_(std::move(input_bias)),
        psi_q_acc_(std::move(psi_q_acc)),
        psi_q_(std::move(psi_q)),
        psi_tau_(std::move(psi_tau)) {
    const int mn = m_ * n_, pn = p_ * n_;
    if (input_bias_.rows() != mn || input_bias_.cols() != n_ || tracking_hessian_.rows() != mn ||
        tracking_hessian_.cols() != mn || tracking_gain_.rows() != mn ||
        tracking_gain_.cols() != pn || input_hessian_.rows() != mn ||
        input_hessian_.cols() != mn || psi_q_acc_.rows() != pn || psi_q_acc_.cols() != mn ||
        psi_q_.rows() != pn || psi_q_.cols() != pn || psi_tau_.rows() != mn ||
        psi_tau_.cols() != mn)
      throw std::invalid_argument("the MPC's matrices do not match n = " + std::to_string(n_) +
                                  ", p = " + std::to_string(p_) + ", m = " +
                                  std::to_string(m_));
    block_.setZero(mn, mn);
    hessian_.setZero(mn, mn);
    work_.setZero(mn, mn);
    d_.setZero(pn);
    rhs_.setZero(mn);
    acc_.setZero(mn);
    inputs_.setZero(mn);
    tracking_.setZero(pn);
    effort_.setZero(mn);
    bias_.setZero(mn);
    cholesky_ = Eigen::LLT<Matrix>(mn);
  }

  int n() const override { return n_; }
  int reference_width() const override { return p_ * n_; }
  bool has_objective() const override { return true; }
  void set_dynamics(Dynamics& dynamics) { dynamics_ = &dynamics; }

  int step(const double* q, const double* dq, const double* reference, double* tau,
           double* objective) override {
    dynamics_->evaluate(q, dq);
    const Matrix& M = dynamics_->mass();
    const Vector& h = dynamics_->bias();
    for (int j = 0; j < p_; ++j)
      for (int i = 0; i < n_; ++i)
        d_[j * n_ + i] = reference[j * n_ + i] - (q[i] + step_times_[j] * dq[i]);
    for (int j = 0; j < m_; ++j) block_.block(j * n_, j * n_, n_, n_) = M;
    work_.noalias() = block_ * input_hessian_;
    hessian_ = tracking_hessian_;
    hessian_.noalias() += work_ * block_;
    rhs_.noalias() = tracking_gain_ * d_;
    bias_.noalias() = input_bias_ * h;
    rhs_.noalias() -= block_ * bias_;
    cholesky_.compute(hessian_);
    if (cholesky_.info() != Eigen::Success) return kLawNotPositiveDefinite;
    acc_ = cholesky_.solve(rhs_);
    for (int j = 0; j < m_; ++j)
      inputs_.segment(j * n_, n_).noalias() = M.transpose() * acc_.segment(j * n_, n_) + h;
    tracking_.noalias() = psi_q_acc_ * acc_;
    tracking_.noalias() -= psi_q_ * d_;
    effort_.noalias() = psi_tau_ * inputs_;
    const double value = tracking_.squaredNorm() + effort_.squaredNorm();
    if (!inputs_.head(n_).allFinite() || !std::isfinite(value)) return kLawNotFinite;
    Eigen::Map<Vector>(tau, n_) = inputs_.head(n_);
    *objective = value;
    return kLawOk;
  }

 private:
  Dynamics* dynamics_;
  int n_, p_, m_;
  Vector step_times_;
  Matrix tracking_hessian_, tracking_gain_, input_hessian_, input_bias_, psi_q_acc_, psi_q_,
      psi_tau_;
  Matrix block_, hessian_, work_;
  Vector d_, rhs_, acc_, inputs_, tracking_, effort_, bias_;
  Eigen::LLT<Matrix> cholesky_;
};

// Conditional integration (saturation.py's integrate_within): τ = law(I⁺); where τ is at or
// beyond a limit and the error pushes it further out the integral keeps I⁻ and τ is computed
// again; then τ is clipped. `law(I, out)` writes τ for the integral I.
template <typename Law>
void integrate_within(const Law& law, const Vector& before, Vector& after, const Vector& error,
                      const Vector& low, const Vector& high, Vector& tau) {
  law(after, tau);
  bool any = false;
  const auto n = tau.size();
  for (Eigen::Index i = 0; i < n; ++i) {
    const bool hold = (tau[i] >= high[i] && error[i] > 0.0) || (tau[i] <= low[i] && error[i] < 0.0);
    if (hold) {
      after[i] = before[i];
      any = true;
    }
  }
  if (any) law(after, tau);
  for (Eigen::Index i = 0; i < n; ++i) tau[i] = std::min(std::max(tau[i], low[i]), high[i]);
}

// Limits (low, high) per segment; `limited` false: none (±inf, the unclipped law).
struct Limits {
  Vector low, high;
  bool limited = false;
};

// A law's gains and limits checked to have n entries each.
inline void check_sizes(const char* law, int n, std::initializer_list<const Vector*> gains,
                        const Limits& limits) {
  bool ok = !limits.limited || (limits.low.size() == n && limits.high.size() == n);
  for (const Vector* gain : gains) ok = ok && gain->size() == n;
  if (!ok)
    throw std::invalid_argument(std::string(law) + "'s gains and limits must have n = " +
                                std::to_string(n) + " entries");
}

// The PID of Table II (pid.py): e = q_d − q, I ← I + e Δt, d = (e − e₋)/Δt (0 at the first
// step), τ = K_p e + K_i I + K_d d, with the limits' conditional integration. The reference
// row is q_d(t), n values.
class PidLaw : public ControlLaw {
 public:
  PidLaw(Vector kp, Vector ki, Vector kd, double dt, Limits limits)
      : n_(static_cast<int>(kp.size())),
        kp_(std::move(kp)),
        ki_(std::move(ki)),
        kd_(std::move(kd)),
        dt_(dt),
        limits_(std::move(limits)) {
    check_sizes("the PID", n_, {&ki_, &kd_}, limits_);
    integral_.setZero(n_);
    previous_.setZero(n_);
    error_.setZero(n_);
    derivative_.setZero(n_);
    after_.setZero(n_);
    tau_.setZero(n_);
  }

  int n() const override { return n_; }
  int reference_width() const override { return n_; }
  void reset() override {
    integral_.setZero();
    previous_.setZero();
    started_ = false;
  }
  bool started() const { return started_; }
  const Vector& integral() const { return integral_; }
  const Vector& previous_error() const { return previous_; }
  // The state a Python step left (pid.py's _integral and _previous_error).
  void set_state(const Vector& integral, const Vector& previous) {
    integral_ = integral;
    previous_ = previous;
    started_ = true;
  }

  int step(const double* q, const double*, const double* reference, double* tau,
           double*) override {
    for (int i = 0; i < n_; ++i) error_[i] = reference[i] - q[i];
    if (started_) {
      derivative_ = (error_ - previous_) / dt_;
    } else {
      integral_.setZero();
      derivative_.setZero();
    }
    after_ = integral_ + error_ * dt_;
    const auto law = [&](const Vector& integral, Vector& out) {
      out = kp_.cwiseProduct(error_) + ki_.cwiseProduct(integral) + kd_.cwiseProduct(derivative_);
    };
    if (limits_.limited)
      integrate_within(law, integral_, after_, error_, limits_.low, limits_.high, tau_);
    else
      law(after_, tau_);
    if (!tau_.allFinite()) return kLawNotFinite;
    integral_ = after_;
    previous_ = error_;
    started_ = true;
    Eigen::Map<Vector>(tau, n_) = tau_;
    return kLawOk;
  }

 private:
  int n_;
  Vector kp_, ki_, kd_;
  double dt_;
  Limits limits_;
  Vector integral_, previous_, error_, derivative_, after_, tau_;
  bool started_ = false;
};

// Computed torque (computed_torque.py): e = q_d − q, ė = q̇_d − q̇, I⁺ = I + e Δt,
// τ = M(q) (q̈_d + K_p e + K_d ė + K_i I⁺) + h(q, q̇), with the limits' conditional
// integration. The reference row is (q_d, q̇_d, q̈_d) at t, 3n values.
class ComputedTorqueLaw : public ControlLaw {
 public:
  ComputedTorqueLaw(Dynamics& dynamics, Vector kp, Vector kd, Vector ki, double dt,
                    Limits limits)
      : dynamics_(&dynamics),
        n_(dynamics.n()),
        kp_(std::move(kp)),
        kd_(std::move(kd)),
        ki_(std::move(ki)),
        dt_(dt),
        limits_(std::move(limits)) {
    check_sizes("computed torque", n_, {&kp_, &kd_, &ki_}, limits_);
    integral_.setZero(n_);
    error_.setZero(n_);
    feedback_.setZero(n_);
    after_.setZero(n_);
    tau_.setZero(n_);
  }

  int n() const override { return n_; }
  int reference_width() const override { return 3 * n_; }
  void reset() override { integral_.setZero(); }
  void set_dynamics(Dynamics& dynamics) { dynamics_ = &dynamics; }
  const Vector& integral() const { return integral_; }
  void set_integral(const Vector& integral) { integral_ = integral; }

  int step(const double* q, const double* dq, const double* reference, double* tau,
           double*) override {
    dynamics_->evaluate(q, dq);
    const Matrix& M = dynamics_->mass();
    const Vector& h = dynamics_->bias();
    const double* q_d = reference;
    const double* dq_d = reference + n_;
    const double* ddq_d = reference + 2 * n_;
    for (int i = 0; i < n_; ++i) {
      error_[i] = q_d[i] - q[i];
      feedback_[i] = ddq_d[i] + kp_[i] * error_[i] + kd_[i] * (dq_d[i] - dq[i]);
    }
    after_ = integral_ + error_ * dt_;
    const auto law = [&](const Vector& integral, Vector& out) {
      out.noalias() = M * (feedback_ + ki_.cwiseProduct(integral));
      out += h;
    };
    if (limits_.limited)
      integrate_within(law, integral_, after_, error_, limits_.low, limits_.high, tau_);
    else
      law(after_, tau_);
    if (!tau_.allFinite()) return kLawNotFinite;
    integral_ = after_;
    Eigen::Map<Vector>(tau, n_) = tau_;
    return kLawOk;
  }

 private:
  Dynamics* dynamics_;
  int n_;
  Vector kp_, kd_, ki_;
  double dt_;
  Limits limits_;
  Vector integral_, error_, feedback_, after_, tau_;
};

}  // namespace softmpc::core
