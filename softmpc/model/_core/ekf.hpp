// One whole update of the extended Kalman filter for the plant with the ideal torque input
// (u = τ, x = (q, q̇), no actuator state, elastic segments), adapting any of the stiffness,
// damping and command offset: the prediction over the period with the command held, then
// the correction with the sample q. softmpc/estimators/ekf.py (ExtendedKalmanFilter with
// its transition, softmpc/estimators/transition.py, and the adapted plant,
// softmpc/estimators/adapted.py) is the reference; docs/estimation.md the model.
//
// In the scaled state s = (q, q̇ / ω₀, v / S_v), with the adapted values v, ΔK = W_K (v − v₀),
// ΔD = W_D (v − v₀) and o = W_o v:
//
//   τ = u + o − ΔK ∘ q − ΔD ∘ q̇,   q̈, ∂q̈/∂q, ∂q̈/∂q̇, M⁻¹ from Derivatives::compute,
//   A = [[0, I], [∂q̈/∂q − M⁻¹ diag ΔK, ∂q̈/∂q̇ − M⁻¹ diag ΔD]],
//   F = [[0], [M⁻¹ (−diag(q) W_K − diag(q̇) W_D + W_o)]],
//   expm([[J Δt, (f, 0) Δt], [0, 0]]) (scaled) = [[Φ, Γ], [0, 1]],   s ← s + Γ,
//   P ← Φ (P + ½ Q_c Δt) Φᵀ + ½ Q_c Δt,
//   S = P_qq + R,  Kᵀ = S⁻¹ P_q·,  s ← s + (y − s_q) Kᵀ,  P ← sym(P − P_·q Kᵀ),
//   v ← clip(v, lower, upper),
//
// the exponential by the same scaling-and-squaring [13/13] Padé approximant as
// transition.py's _pade13_exponential (Higham 2005, Algorithm 2.3, s from ‖G‖_F ≤ θ₁₃).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>

#include "common.hpp"
#include "derivatives.hpp"
#include "dynamics.hpp"

namespace softmpc::core {

// Status codes of IdealTorqueEkf::update (softmpc.estimators.ekf turns them into errors).
constexpr int kEkfOk = 0;
constexpr int kEkfInput = 1;        // the sample or the command is not finite
constexpr int kEkfModel = 2;        // M(q) not positive definite at the estimate
constexpr int kEkfNotFinite = 3;    // the rate or its Jacobian is not finite
constexpr int kEkfInnovation = 4;   // the innovation covariance is not positive definite
constexpr int kEkfDiverged = 5;     // the corrected estimate is not finite

// e^G by scaling and squaring the [13/13] Padé approximant; false if G is not finite.
class Pade13 {
 public:
  explicit Pade13(int k) {
    x2_.setZero(k, k);
    x4_.setZero(k, k);
    x6_.setZero(k, k);
    u_.setZero(k, k);
    v_.setZero(k, k);
    work_.setZero(k, k);
    lu_ = Eigen::PartialPivLU<Matrix>(k);
  }

  bool compute(Matrix& g, Matrix& result) {
    static constexpr std::array<double, 14> b = {
        64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
        129060195264000.0,   10559470521600.0,    670442572800.0,     33522128640.0,
        1323241920.0,        40840800.0,          960960.0,           16380.0,
        182.0,               1.0};
    constexpr double theta13 = 5.371920351148152;
    const double squared_norm = g.squaredNorm();
    if (!std::isfinite(squared_norm)) return false;
    int squarings = 0;
    if (squared_norm > theta13 * theta13) {
      squarings = static_cast<int>(
          std::ceil(0.5 * std::log2(squared_norm / (theta13 * theta13))));
      g *= std::pow(0.5, squarings);
    }
    const auto k = g.rows();
    const auto identity = Matrix::Identity(k, k);
    x2_.noalias() = g * g;
    x4_.noalias() = x2_ * x2_;
    x6_.noalias() = x4_ * x2_;
    work_ = b[13] * x6_ + b[11] * x4_ + b[9] * x2_;
    u_.noalias() = x6_ * work_;
    u_ += b[7] * x6_ + b[5] * x4_ + b[3] * x2_ + b[1] * identity;
    work_.noalias() = g * u_;
    u_ = work_;
    work_ = b[12] * x6_ + b[10] * x4_ + b[8] * x2_;
    v_.noalias() = x6_ * work_;
    v_ += b[6] * x6_ + b[4] * x4_ + b[2] * x2_ + b[0] * identity;
    // V − U is nonsingular for ‖X‖ ≤ θ₁₃ (its eigenvalues are the Padé denominator's values)
    lu_.compute(v_ - u_);
    result = lu_.solve(v_ + u_);
    for (int i = 0; i < squarings; ++i) {
      work_.noalias() = result * result;
      result = work_;
    }
    return true;
  }

 private:
  Matrix x2_, x4_, x6_, u_, v_, work_;
  Eigen::PartialPivLU<Matrix> lu_;
};

class IdealTorqueEkf {
 public:
  // n coordinates, the period dt [s], the scale S of s = (q, q̇, v) (2n + p), the diagonal
  // of ½ Q_c Δt (2n + p), the measurement covariance R (n x n), the directions W_K, W_D
  // (n x p), W_o (n x p), v₀ and the values' bounds (p).
  IdealTorqueEkf(int n, double dt, Vector scale, Vector half_qc, Matrix measurement,
                 Matrix stiffness, Matrix damping, Matrix offset, Vector initial, Vector lower,
                 Vector upper)
      : n_(n),
        p_(static_cast<int>(initial.size())),
        size_(2 * n + p_),
        half_qc_(std::move(half_qc)),
        measurement_(std::move(measurement)),
        stiffness_(std::move(stiffness)),
        damping_(std::move(damping)),
        offset_(std::move(offset)),
        initial_(std::move(initial)),
        lower_(std::move(lower)),
        upper_(std::move(upper)),
        pade_(size_ + 1) {
    const auto size = static_cast<Eigen::Index>(size_);
    const auto check = [](bool ok, const std::string& what) {
      if (!ok) throw std::invalid_argument(what);
    };
    check(n > 0 && dt > 0.0, "n must be > 0 and dt > 0");
    check(scale.size() == size && half_qc_.size() == size,
          "scale and half_qc must have 2n + p = " + std::to_string(size_) + " entries");
    check(measurement_.rows() == n && measurement_.cols() == n, "R must be n x n");
    for (const Matrix* w : {&stiffness_, &damping_, &offset_})
      check(w->rows() == n && w->cols() == p_, "W_K, W_D and W_o must be n x p");
    check(lower_.size() == p_ && upper_.size() == p_, "lower and upper must have p entries");
    uses_stiffness_ = stiffness_.cwiseAbs().sum() > 0.0;
    uses_damping_ = damping_.cwiseAbs().sum() > 0.0;
    uses_offset_ = offset_.cwiseAbs().sum() > 0.0;
    value_scale_ = scale.tail(p_);
    x_scale_ = scale.head(2 * n);
    // [A | F | f] scaled: J_ij S_j / S_i Δt, f_i Δt / S_i (transition.py's _j_scale)
    j_scale_.setZero(2 * n, size + 1);
    for (int i = 0; i < 2 * n; ++i) {
      for (int j = 0; j < size_; ++j) j_scale_(i, j) = scale[j] / scale[i] * dt;
      j_scale_(i, size_) = dt / scale[i];
    }
    block_.setZero(size + 1, size + 1);
    exponential_.setZero(size + 1, size + 1);
    jacobian_.setZero(2 * n, size + 1);
    jacobian_.block(0, n, n, n).setIdentity();
    ddq_.setZero(n);
    tau_.setZero(n);
    ddq_q_.setZero(n, n);
    ddq_dq_.setZero(n, n);
    m_inv_.setZero(n, n);
    torque_.setZero(n, p_);
    s_.setZero(size);
    covariance_.setZero(size, size);
    gain_t_.setZero(n, size);
    set_values(initial_);
  }

  int n() const { return n_; }
  int size() const { return size_; }
  // The adapted values v after the last successful update (v₀ before the first).
  const Vector& values() const { return values_; }
  // Take the adapted values v (p) of the model the next update starts from (ΔK, ΔD, o).
  void set_values(const Vector& values) {
    if (values.size() != p_)
      throw std::invalid_argument("values must have " + std::to_string(p_) + " entries");
    values_ = values;
    const Vector d = values_ - initial_;
    delta_k_ = stiffness_ * d;
    delta_d_ = damping_ * d;
    offset_value_ = offset_ * values_;
  }

  // The state s the last update computed (also when it failed as kEkfDiverged).
  const Vector& state() const { return s_; }

  // One update of s (size) and P (size x size, row-major) in place with the sample y (n)
  // [rad] after the command u (n) [N·m] was held over the period; s and P are left as they
  // were unless the status is kEkfOk.
  int update(Dynamics& dynamics, Derivatives& derivatives, double* s, double* P,
             const double* y, const double* u) {
    using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    const int n = n_, nx = 2 * n_;
    Eigen::Map<Vector> s_in(s, size_);
    Eigen::Map<RowMatrix> p_in(P, size_, size_);
    Eigen::Map<const Vector> y_v(y, n), u_v(u, n);
    if (!y_v.allFinite() || !u_v.allFinite()) return kEkfInput;
    // the linearisation [A | F | f] at x (adapted.py's linearisation)
    const Vector x = s_in.head(nx).cwiseProduct(x_scale_);
    const auto q = x.head(n), dq = x.tail(n);
    tau_ = u_v;
    if (uses_offset_) tau_ += offset_value_;
    if (uses_stiffness_) tau_ -= delta_k_.cwiseProduct(q);
    if (uses_damping_) tau_ -= delta_d_.cwiseProduct(dq);
    if (!derivatives.compute(dynamics, x.data(), x.data() + n, tau_.data(), ddq_.data(), ddq_q_,
                             ddq_dq_, m_inv_))
      return kEkfModel;
    auto lower_rows = jacobian_.middleRows(n, n);
    lower_rows.leftCols(n) = ddq_q_;
    if (uses_stiffness_) lower_rows.leftCols(n) -= m_inv_ * delta_k_.asDiagonal();
    lower_rows.middleCols(n, n) = ddq_dq_;
    if (uses_damping_) lower_rows.middleCols(n, n) -= m_inv_ * delta_d_.asDiagonal();
    if (p_ > 0) {
      torque_.setZero();
      if (uses_stiffness_) torque_ -= q.asDiagonal() * stiffness_;
      if (uses_damping_) torque_ -= dq.asDiagonal() * damping_;
      if (uses_offset_) torque_ += offset_;
      lower_rows.middleCols(nx, p_).noalias() = m_inv_ * torque_;
    }
    jacobian_.col(size_).head(n) = dq;
    jacobian_.col(size_).tail(n) = ddq_;
    // the period's exponential (transition.py's step)
    block_.topRows(nx) = jacobian_.cwiseProduct(j_scale_);
    if (!pade_.compute(block_, exponential_)) return kEkfNotFinite;
    s_ = s_in + exponential_.col(size_).head(size_);
    const auto phi = exponential_.topLeftCorner(size_, size_);
    // the covariance transition (ekf.py's propagate)
    covariance_ = p_in;
    covariance_.diagonal() += half_qc_;
    Matrix propagated = phi * covariance_ * phi.transpose();
    propagated.diagonal() += half_qc_;
    // the correction (ekf.py's _correct), q alone measured
    const Matrix ph = propagated.leftCols(n);
    cholesky_.compute(ph.topRows(n) + measurement_);
    if (cholesky_.info() != Eigen::Success) return kEkfInnovation;
    gain_t_ = cholesky_.solve(ph.transpose());
    s_.noalias() += gain_t_.transpose() * (y_v - s_.head(n));
    propagated.noalias() -= ph * gain_t_;
    covariance_ = 0.5 * (propagated + propagated.transpose());
    if (!std::isfinite(s_.sum() + covariance_.sum())) return kEkfDiverged;
    if (p_ > 0) {
      values_ = s_.tail(p_).cwiseProduct(value_scale_).cwiseMax(lower_).cwiseMin(upper_);
      s_.tail(p_) = values_.cwiseQuotient(value_scale_);
      set_values(Vector(values_));
    }
    s_in = s_;
    p_in = covariance_;
    return kEkfOk;
  }

 private:
  int n_, p_, size_;
  Vector half_qc_;
  Matrix measurement_, stiffness_, damping_, offset_;
  Vector initial_, lower_, upper_;
  bool uses_stiffness_ = false, uses_damping_ = false, uses_offset_ = false;
  Vector value_scale_, x_scale_, values_, delta_k_, delta_d_, offset_value_;
  Matrix j_scale_, block_, exponential_, jacobian_;
  Vector ddq_, tau_, s_;
  Matrix ddq_q_, ddq_dq_, m_inv_, torque_, covariance_, gain_t_;
  Eigen::LLT<Matrix> cholesky_;
  Pade13 pade_;
};

}  // namespace softmpc::core
