// A rollout of the plant under a held input, period by period, by the implicit midpoint
// rule with `substeps` fixed steps per period, and its forward sensitivities S = ∂x/∂p with
// respect to P parameters p (softmpc/sim/sensitivity.py is the caller, docs/identification.md
// the equations). One step of size h with the command u held, x_m = x + h/2 k:
//
//   k = f(x + h/2 k, u),  x⁺ = x + h k                   (k by Newton's method)
//   (I − h/2 A_m) S⁺ = (I + h/2 A_m) S + h (B_m ∂u/∂p + F_m)
//
// the exact derivative of the step (the implicit function theorem on its equation; S_m =
// (S + S⁺)/2), with A = ∂f/∂x and B = ∂f/∂u analytical (Plant::jacobians: derivatives.hpp
// and the actuator's jacobians()) at the midpoint, and F = ∂f/∂p there: for a parameter
// that enters the dynamics as a stiffness or damping, F's q̈ rows are
// −M⁻¹ (∂K/∂p q + ∂D/∂p q̇) (a LinearField); for another parameter of the model, the forward
// difference (f_p(x_m) − f(x_m)) / step of a perturbed plant's vector field at the same
// state (a FieldDifference); zero for one that enters only through the input or the initial state.
// Newton's iterations are chord steps with I − h/2 A of the last midpoint, then one full
// step with A at the new midpoint. The state is x = (q, q̇, z) of the plant's actuator (none:
// the ideal torque); no rigid joints, no viscoelastic branches.
#pragma once

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>

#include "actuators.hpp"
#include "common.hpp"
#include "derivatives.hpp"
#include "plant.hpp"

namespace softmpc::core {

// Newton's method did not meet its tolerance within kNewtonIterations at a step.
constexpr int kNotConverged = 4;
constexpr int kNewtonIterations = 30;
// A step's chord iterations have converged when the change of the new state is below
// kNewtonTolerance (1 + |x_i|) in every entry; the full Newton step after them squares it.
constexpr double kNewtonTolerance = 1e-7;

// A parameter of the model as a perturbed plant: F's column `column` is
// (f_plus(x, u) − f(x, u)) / step.
struct FieldDifference {
  Plant* plus;
  int column;
  double step;
};

// A parameter that moves the dynamics' stiffness and damping: ∂K/∂p and ∂D/∂p per coordinate.
struct LinearField {
  int column;
  Vector stiffness;
  Vector damping;
};

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

class Sensitivity {
 public:
  // The rollout from x0 over `periods` periods of dt, the command of period k the row k of
  // u (periods x n_u) and its derivative du[k] (n_u x P, row-major, periods of them); S0 the
  // initial sensitivity (nx x P, row-major). Writes X (periods + 1 rows of nx) and, for P > 0,
  // S (periods + 1 blocks of nx x P, row-major). Returns (status, failing period or -1);
  // on failure X and S after that period are left as they were.
  std::pair<int, int> rollout(Plant& plant, Derivatives& derivatives,
                              const double* x0, const double* s0, const double* u,
                              const double* du, int periods, int parameters, double dt,
                              int substeps, const std::vector<FieldDifference>& fields,
                              const std::vector<LinearField>& linear, double q_bound,
                              double dq_bound, double* x_out, double* s_out) {
    const int n = plant.n(), nx = plant.state_size(), nu = plant.input_size();
    const int p = parameters;
    resize(n, nx, nu, p);
    const double h = dt / substeps;
    Vector x = Eigen::Map<const Vector>(x0, nx);
    Matrix S = Eigen::Map<const RowMatrix>(s0, nx, p);
    Eigen::Map<RowMatrix>(x_out, 1, nx) = x.transpose();
    if (p > 0) Eigen::Map<RowMatrix>(s_out, nx, p) = S;
    bool have_matrix = false;
    for (int k = 0; k < periods; ++k) {
      const double* uk = u + static_cast<std::ptrdiff_t>(k) * nu;
      Eigen::Map<const RowMatrix> duk(du + static_cast<std::ptrdiff_t>(k) * nu * p, nu, p);
      for (int j = 0; j < substeps; ++j) {
        if (!have_matrix) {  // the first step: A at x itself, k from f(x)
          if (!evaluate(plant, derivatives, x, uk, f_, a_, b_))
            return {kNotPositiveDefinite, k};
          lu_.compute(identity_ - (0.5 * h) * a_);
          slope_ = lu_.solve(f_);
          have_matrix = true;
        }
        // Chord iterations on G(k) = k − f(x + h/2 k) with the last midpoint's I − h/2 A.
        bool converged = false;
        for (int iteration = 0; iteration < kNewtonIterations; ++iteration) {
          mid_ = x + (0.5 * h) * slope_;
          if (!plant.state_derivative(mid_, uk, f_)) return {kNotPositiveDefinite, k};
          delta_ = lu_.solve(f_ - slope_);
          slope_ += delta_;
          if (!slope_.allFinite()) break;
          if ((((h * delta_).array().abs()) <=
               kNewtonTolerance * (1.0 + (x + h * slope_).array().abs()))
                  .all()) {
            converged = true;
            break;
          }
        }
        if (!converged) {
          if (!slope_.allFinite()) return {kOutOfRange, k};
          return {kNotConverged, k};
        }
        // A, B and f at the midpoint, a last full Newton step with them (its change is
        // second order in the chord's last one), the new iteration matrix.
        mid_ = x + (0.5 * h) * slope_;
        if (!evaluate(plant, derivatives, mid_, uk, f_, a_, b_))
          return {kNotPositiveDefinite, k};
        lu_.compute(identity_ - (0.5 * h) * a_);
        slope_ += lu_.solve(f_ - slope_);
        if (p > 0) {
          field(fields, linear, mid_, uk, field_);
          rhs_ = S + (0.5 * h) * (a_ * S);
          rhs_.noalias() += h * (b_ * duk);
          rhs_ += h * field_;
          S = lu_.solve(rhs_);
        }
        x += h * slope_;
        if (!in_range(x, n, q_bound, dq_bound)) return {kOutOfRange, k};
      }
      Eigen::Map<RowMatrix>(x_out + static_cast<std::ptrdiff_t>(k + 1) * nx, 1, nx) =
          x.transpose();
      if (p > 0)
        Eigen::Map<RowMatrix>(s_out + static_cast<std::ptrdiff_t>(k + 1) * nx * p, nx, p) = S;
    }
    return {kOk, -1};
  }

 private:
  void resize(int n, int nx, int nu, int p) {
    identity_ = Matrix::Identity(nx, nx);
    for (Vector* v : {&f_, &slope_, &mid_, &delta_, &fp_}) v->setZero(nx);
    a_.setZero(nx, nx);
    b_.setZero(nx, nu);
    for (Matrix* m : {&field_, &rhs_}) m->setZero(nx, p);
    work_.setZero(n);
    m_inv_.setZero(n, n);
  }

  // f(x, u), A = ∂f/∂x and B = ∂f/∂u (Plant::jacobians), M⁻¹ into m_inv_ for field();
  // false if M(q) is not positive definite.
  bool evaluate(Plant& plant, Derivatives& derivatives, const Vector& x, const double* u,
                Vector& f, Matrix& A, Matrix& B) {
    if (!plant.jacobians(derivatives, x, u, f, A, &B)) return false;
    m_inv_ = plant.inverse_mass();
    return true;
  }

  // F = ∂f/∂p at (x, u), f_ and m_inv_ being evaluate()'s there: the linear fields and the
  // forward differences, zero in the other columns.
  void field(const std::vector<FieldDifference>& fields, const std::vector<LinearField>& linear,
             const Vector& x, const double* u, Matrix& F) {
    const int n = static_cast<int>(m_inv_.rows());
    F.setZero();
    for (const LinearField& l : linear) {
      work_ = l.stiffness.cwiseProduct(x.head(n)) + l.damping.cwiseProduct(x.segment(n, n));
      F.col(l.column).segment(n, n) = -(m_inv_ * work_);
    }
    for (const FieldDifference& d : fields) {
      if (d.plus->state_derivative(x, u, fp_))
        F.col(d.column) = (fp_ - f_) / d.step;
      else
        F.col(d.column).setConstant(std::nan(""));
    }
  }

  Matrix identity_, a_, b_, field_, rhs_;
  Vector f_, slope_, mid_, delta_, fp_;
  Vector work_;
  Matrix m_inv_;
  Eigen::PartialPivLU<Matrix> lu_;
};

}  // namespace softmpc::core
