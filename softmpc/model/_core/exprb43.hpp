// advance_exprb43: a whole control period of the exponential Rosenbrock method exprb43 with
// the error control of softmpc/sim/integrators/exprb43.py (substeps doubled until every
// substep's error estimate of q is within the tolerance), the same step as exprb43.py's
// exponential_rosenbrock4_step. Its Jacobian A = ∂f/∂x is the plant's analytical one
// (Plant::jacobians, as exprb43.py takes Plant.derivative_jacobians') where the plant has
// it (Plant::analytic(): no contacts, no tip force), else forward differences
// (finite_difference_jacobian's). Its φ
// matrices are computed here by an eigendecomposition or a Taylor exponential of the
// augmented matrix (exprb43.py takes SciPy's expm of it); the module's phi_functions
// exposes them for the tests.
#pragma once

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <memory>
#include <tuple>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "common.hpp"
#include "derivatives.hpp"
#include "plant.hpp"

namespace softmpc::core {

// exprb43's constants (softmpc/sim/integrators/exprb43.py): φ0..φ4 blocks of the augmented
// matrix, its Taylor exponential, the eigenvector-condition switch and the scalar series
// radius.
constexpr int kPhiBlocks = 5;
constexpr int kTaylorDegree = 12;
constexpr double kTaylorNorm = 0.25;
constexpr double kEigenvectorCondition = 1e6;
constexpr double kSeriesRadius = 0.5;
constexpr double kRelativeStep = 1.5e-8;  // finite_difference_jacobian's default

inline double inverse_factorial(int k) {
  double value = 1.0;
  for (int i = 2; i <= k; ++i) value *= i;
  return 1.0 / value;
}

// φ1(z), φ3(z), φ4(z) of one complex z: a Taylor series near 0, else the recurrence.
inline void phi_scalars(Complex z, Complex& p1, Complex& p3, Complex& p4) {
  if (std::abs(z) < kSeriesRadius) {
    Complex p = inverse_factorial(20);
    for (int j = 15; j >= 0; --j) p = p * z + inverse_factorial(4 + j);
    p4 = p;
    p3 = z * p4 + inverse_factorial(3);
    p1 = z * (z * p3 + 0.5) + 1.0;
    return;
  }
  p1 = (std::exp(z) - 1.0) / z;
  p3 = ((p1 - 1.0) / z - 0.5) / z;
  p4 = (p3 - inverse_factorial(3)) / z;
}

// φ1(hA/2), φ1(hA), φ3(hA), φ4(hA) of a real square matrix A, exprb43's matrices (the
// same as softmpc.sim.integrators.exprb43.phi_functions, by other routes). With A = V Λ V⁻¹
// well conditioned, φ(hA) v = V (φ(hΛ) ⊙ (V⁻¹ v)): apply() takes that route, which a step
// needs (five products of a φ with a vector), without forming a matrix; form() writes the
// four matrices (the module's phi_functions, for the tests). Otherwise the matrices come
// from the augmented matrix exponential and apply() multiplies by them.
//
// States that only decay on their own (trailing rows of A zero but for their diagonal
// entry: a pressure lag's chambers, ṗ = (p_cmd − p) / T) make A = [[A₁, A₁₂], [0, D]] with
// D diagonal; then only A₁ is decomposed, A₁ = V₁ Λ₁ V₁⁻¹, and D's eigenvalue d_j has the
// eigenvector [w_j; e_j], (A₁ − d_j I) w_j = −A₁₂ e_j, w_j = −V₁ s_j with
// s_j = (Λ₁ − d_j)⁻¹ V₁⁻¹ A₁₂ e_j, so V = [[V₁, −V₁ S], [0, I]] and V⁻¹ = [[V₁⁻¹, S],
// [0, I]]: the decomposition of A at the cost of A₁'s (the 2n × 2n of the mechanics). V's
// condition number is then taken as the bound ‖V‖₁ ‖V⁻¹‖₁ ≤
// max(‖V₁‖₁, ‖V₁‖₁ ‖S‖₁ + 1) · max(‖V₁⁻¹‖₁, ‖S‖₁ + 1).
struct PhiFunctions {
  enum Which { kHalfPhi1 = 0, kPhi1 = 1, kPhi3 = 2, kPhi4 = 3 };
  Matrix half_phi1, phi1, phi3, phi4;  // by the augmented route, or after form()
  bool augmented = false;  // whether the last compute() took the augmented route

  // By the eigendecomposition when its eigenvectors are well conditioned (the LU's
  // estimate of V's 1-norm condition number, or its bound of the class comment, below
  // kEigenvectorCondition; not when
  // `force_augmented`), else by the augmented matrix exponential.
  void compute(const Matrix& A, double h, bool force_augmented = false) {
    const int d = static_cast<int>(A.rows());
    augmented = false;
    if (!A.allFinite()) {  // NaN φ's: the step's state is NaN and fails the range check
      for (Matrix* m : {&half_phi1, &phi1, &phi3, &phi4})
        m->setConstant(d, d, std::numeric_limits<double>::quiet_NaN());
      augmented = true;
      return;
    }
    if (!force_augmented && decompose(A)) {
      const ComplexVector& lambda = lambda_;
      double condition = 1.0 / lu_.rcond();
      if (m_ < d) {  // the bound of the class comment
        const double norm1 = vectors_.cwiseAbs().colwise().sum().maxCoeff();
        const double norm_s = scaled_.cwiseAbs().colwise().sum().maxCoeff();
        condition = std::max(norm1, norm1 * norm_s + 1.0) *
                    std::max(condition / norm1, norm_s + 1.0);
      }
      const bool finite = vectors_.allFinite() && scaled_.allFinite();
      if (finite && std::isfinite(condition) && condition < kEigenvectorCondition) {
        for (auto& v : scalars_) v.resize(d);
        int j = 0;
        while (j < d) {
          Complex unused3, unused4;
          phi_scalars(0.5 * h * lambda[j], scalars_[kHalfPhi1][j], unused3, unused4);
          phi_scalars(h * lambda[j], scalars_[kPhi1][j], scalars_[kPhi3][j],
                      scalars_[kPhi4][j]);
          if (lambda[j].imag() != 0.0 && j + 1 < d) {  // the conjugate: conjugate φ's
            for (auto& v : scalars_) v[j + 1] = std::conj(v[j]);
            j += 2;
          } else {
            j += 1;
          }
        }
        return;
      }
    }
    augmented = true;
    by_augmented_exponential(A, h);
  }

  // A = V Λ V⁻¹ (class comment): V₁ into vectors_, S into scaled_ (m_ x (d − m_), empty
  // without decaying trailing states, m_ = d), Λ into lambda_; false if the eigensolver
  // failed.
  bool decompose(const Matrix& A) {
    const int d = static_cast<int>(A.rows());
    int m = d;  // A₁'s size: the rows above the decaying trailing ones
    while (m > 1) {
      const auto row = A.row(m - 1);
      if (row.head(m - 1).cwiseAbs().maxCoeff() != 0.0 ||
          (m < d && row.tail(d - m).cwiseAbs().maxCoeff() != 0.0))
        break;
      --m;
    }
    if (m == 1) m = d;
    m_ = m;
    eigen_.compute(A.topLeftCorner(m, m), true);
    if (eigen_.info() != Eigen::Success) return false;
    vectors_ = eigen_.eigenvectors();
    lu_.compute(vectors_);
    lambda_.resize(d);
    lambda_.head(m) = eigen_.eigenvalues();
    scaled_.resize(m, d - m);
    if (m == d) return true;
    scaled_ = lu_.solve(A.topRightCorner(m, d - m).cast<Complex>());
    for (int j = 0; j < d - m; ++j) {
      const double decay = A(m + j, m + j);
      lambda_[m + j] = decay;
      scaled_.col(j).array() /= lambda_.head(m).array() - decay;
    }
    return true;
  }

  // out = φ v for the φ `which` of the last compute().
  void apply(Which which, const Vector& v, Vector& out) {
    if (augmented) {
      const Matrix* matrices[4] = {&half_phi1, &phi1, &phi3, &phi4};
      out.noalias() = *matrices[which] * v;
      return;
    }
    const int m = m_, t = static_cast<int>(v.size()) - m_;
    coefficients_ = lu_.solve(v.head(m).cast<Complex>());
    if (t > 0) {
      // c = V⁻¹ v = [V₁⁻¹ v₁ + S v₂; v₂], then V (φ ⊙ c) = [V₁ (φ₁ ⊙ c₁ − S (φ₂ ⊙ c₂)); φ₂ ⊙ c₂]
      tail_ = v.tail(t).cast<Complex>().array() * scalars_[which].tail(t).array();
      coefficients_ += scaled_ * v.tail(t).cast<Complex>();
      coefficients_.array() *= scalars_[which].head(m).array();
      coefficients_.noalias() -= scaled_ * tail_;
      out.head(m).noalias() = (vectors_ * coefficients_).real();
      out.tail(t) = tail_.real();
      return;
    }
    coefficients_.array() *= scalars_[which].array();
    out.noalias() = (vectors_ * coefficients_).real();
  }

  // The four φ matrices of the last compute() into half_phi1, phi1, phi3 and phi4.
  void form() {
    if (augmented) return;
    const int m = m_, d = m_ + static_cast<int>(scaled_.cols());
    ComplexMatrix full = ComplexMatrix::Identity(d, d), inverse = ComplexMatrix::Identity(d, d);
    // V = [[V₁, −V₁ S], [0, I]], V⁻¹ = [[V₁⁻¹, S], [0, I]] (class comment)
    full.topLeftCorner(m, m) = vectors_;
    full.topRightCorner(m, d - m) = -(vectors_ * scaled_);
    inverse.topLeftCorner(m, m) = lu_.inverse();
    inverse.topRightCorner(m, d - m) = scaled_;
    Matrix* out[4] = {&half_phi1, &phi1, &phi3, &phi4};
    for (int i = 0; i < 4; ++i) *out[i] = ((full * scalars_[i].asDiagonal()) * inverse).real();
  }

  // The top block row of exp(Ã) with
  // Ã = [[hA, I, 0, 0, 0], [0, 0, I, 0, 0], ..., 0] by scaling and squaring of a degree-12
  // Taylor polynomial; exp(Ã/2) gives φ1(hA/2) on the way.
  void by_augmented_exponential(const Matrix& A, double h) {
    const int d = static_cast<int>(A.rows());
    const int size = d * kPhiBlocks;
    Matrix big = Matrix::Zero(size, size);
    big.topLeftCorner(d, d) = h * A;
    for (int k = 0; k < kPhiBlocks - 1; ++k)
      big.block(d * k, d * (k + 1), d, d).setIdentity();
    const double norm = big.cwiseAbs().colwise().sum().maxCoeff();
    const int squarings =
        std::max(1, static_cast<int>(std::ceil(std::log2(norm / kTaylorNorm))));
    const Matrix scaled = big / std::ldexp(1.0, squarings);
    const Matrix identity = Matrix::Identity(size, size);
    Matrix expo = identity + scaled / kTaylorDegree;
    for (int j = kTaylorDegree - 1; j > 0; --j) expo = identity + (scaled * expo) / j;
    for (int i = 0; i < squarings - 1; ++i) expo = expo * expo;
    half_phi1 = 2.0 * expo.block(0, d, d, d);
    expo = expo * expo;
    phi1 = expo.block(0, d, d, d);
    phi3 = expo.block(0, 3 * d, d, d);
    phi4 = expo.block(0, 4 * d, d, d);
  }

  Eigen::EigenSolver<Matrix> eigen_;
  Eigen::PartialPivLU<ComplexMatrix> lu_;  // of A₁'s eigenvectors V₁
  ComplexMatrix vectors_;                  // V₁
  ComplexMatrix scaled_;                   // S (class comment), m_ x (d − m_)
  ComplexVector lambda_;                   // Λ
  ComplexVector tail_;                     // apply()'s φ₂ ⊙ v₂
  int m_ = 0;                              // A₁'s size (the whole of A without decaying states)
  ComplexVector scalars_[4];               // φ(hλ_j) of each φ, by Which
  ComplexVector coefficients_;             // apply()'s V⁻¹ v, then φ ⊙ V⁻¹ v
};

class Exprb43 {
 public:
  // One control period of exprb43 from x (in place) with the command u held: `substeps` (at
  // least 1) substeps of dt / substeps, doubled while a substep's error estimate of q
  // exceeds `tolerance`, as exprb43.py's NumPy path. Returns (status, substeps of the last
  // pass, index of the failing substep or -1). On failure x holds the state the NumPy path
  // reports: before the substep for kNotPositiveDefinite (and stage_q() the q at which M
  // failed), after it for kOutOfRange and kAboveTolerance.
  std::tuple<int, int, int> advance(Plant& plant, double* state, const double* u, double dt,
                                    int substeps, double tolerance, int max_substeps,
                                    double q_bound, double dq_bound) {
    plant_ = &plant;
    n_ = plant.n();
    const int d = plant.state_size();
    if (fx_.size() != d) {
      for (Vector* v : {&fx_, &shifted_, &column_, &u2_, &u3_, &d2_, &d3_, &linear_, &error_,
                        &step_start_, &next_, &product_, &combination_})
        v->setZero(d);
      jac_.setZero(d, d);
    }
    if (stage_q_.size() != n_) stage_q_.setZero(n_);
    analytic_ = plant.analytic();
    if (analytic_ && derivatives_for_ != &plant.dynamics()) {
      derivatives_ = std::make_unique<Derivatives>(plant.dynamics());
      derivatives_for_ = &plant.dynamics();
    }
    Eigen::Map<Vector> x(state, d);
    substeps = std::max(substeps, 1);
    Vector& y = step_start_;
    while (true) {
      const double h = dt / substeps;
      y = x;
      bool accepted = true;
      int j = 0;
      for (; j < substeps; ++j) {
        if (!step(y, u, h, next_, error_)) {
          x = y;
          return {kNotPositiveDefinite, substeps, j};
        }
        y = next_;
        // A substep whose error estimate is too large (NaN included) is refined before its
        // state is judged: a step too coarse for a stiff plant can throw the state anywhere
        // without the plant diverging. At the finest step the state is judged first.
        const bool within_range = in_range(y, n_, q_bound, dq_bound);
        if (!within_range && substeps >= max_substeps) {
          x = y;
          return {kOutOfRange, substeps, j};
        }
        if (!all_within(error_.head(n_), tolerance)) {
          accepted = false;
          break;
        }
        if (!within_range) {
          x = y;
          return {kOutOfRange, substeps, j};
        }
      }
      if (accepted) {
        x = y;
        return {kOk, substeps, -1};
      }
      if (substeps >= max_substeps) {
        x = y;
        return {kAboveTolerance, substeps, j};
      }
      substeps *= 2;
    }
  }

  // The q at which M(q) failed in the last advance() that returned kNotPositiveDefinite.
  const Vector& stage_q() const { return stage_q_; }

 private:
  // One exprb43 step of size h from x (exprb43.py's exponential_rosenbrock4_step): the
  // state after it into x1, the error estimate into error. False if M(q) is not positive
  // definite at a stage (its q in stage_q_).
  bool step(const Vector& x, const double* u, double h, Vector& x1, Vector& error) {
    if (analytic_) {
      if (!plant_->jacobians(*derivatives_, x, u, fx_, jac_)) {
        stage_q_ = x.head(n_);
        return false;
      }
    } else {
      if (!derivative_at(x, u, fx_)) return false;
      if (!jacobian(x, u)) return false;
    }
    phi_.compute(jac_, h);
    phi_.apply(PhiFunctions::kHalfPhi1, fx_, product_);
    u2_ = x + (0.5 * h) * product_;
    if (!derivative_at(u2_, u, d2_)) return false;
    d2_ = d2_ - fx_ - jac_ * (u2_ - x);
    phi_.apply(PhiFunctions::kPhi1, fx_, product_);
    linear_ = x + h * product_;
    phi_.apply(PhiFunctions::kPhi1, d2_, product_);
    u3_ = linear_ + h * product_;
    if (!derivative_at(u3_, u, d3_)) return false;
    d3_ = d3_ - fx_ - jac_ * (u3_ - x);
    combination_ = 12.0 * d3_ - 48.0 * d2_;
    phi_.apply(PhiFunctions::kPhi4, combination_, product_);
    error = h * product_;
    combination_ = 16.0 * d2_ - 2.0 * d3_;
    phi_.apply(PhiFunctions::kPhi3, combination_, product_);
    x1 = linear_ + h * product_ + error;
    return true;
  }

  // ẋ at a stage; on failure its q goes to stage_q_ (the divergence message names it).
  bool derivative_at(const Vector& x, const double* u, Vector& dx,
                     Shared shared = Shared::kNothing) {
    if (plant_->state_derivative(x, u, dx, shared)) return true;
    stage_q_ = x.head(n_);
    return false;
  }

  // ∂f/∂x into jac_ at x (fx_ = f(x), the last evaluation), over the whole state (q, q̇, z):
  // forward differences with δ_j = 1.5e-8 max(1, |x_j|), the kinematic rows [0, I, 0]
  // exact (as exprb43.py's NumPy path). The columns of z come first (they share M(q) and
  // h(q, q̇) with f(x)), then those of q̇ (M(q)), then those of q.
  bool jacobian(const Vector& x, const double* u) {
    const int d = static_cast<int>(x.size());
    const auto column = [&](int j, Shared shared) {
      const double step = kRelativeStep * std::max(1.0, std::abs(x[j]));
      shifted_ = x;
      shifted_[j] += step;
      if (!derivative_at(shifted_, u, column_, shared)) return false;
      jac_.col(j) = (column_ - fx_) / step;
      return true;
    };
    for (int j = 2 * n_; j < d; ++j)
      if (!column(j, Shared::kMassAndBias)) return false;
    for (int j = n_; j < 2 * n_; ++j)
      if (!column(j, Shared::kMass)) return false;
    for (int j = 0; j < n_; ++j)
      if (!column(j, Shared::kNothing)) return false;
    jac_.topRows(n_).setZero();
    jac_.block(0, n_, n_, n_).setIdentity();
    return true;
  }

  Plant* plant_ = nullptr;  // the plant of the current advance()
  int n_ = 0;
  bool analytic_ = false;  // the current plant's A from Plant::jacobians (analytic())
  std::unique_ptr<Derivatives> derivatives_;  // for the dynamics derivatives_for_
  const Dynamics* derivatives_for_ = nullptr;
  Vector fx_, shifted_, column_, u2_, u3_, d2_, d3_, linear_, error_, step_start_, next_,
      stage_q_, product_, combination_;
  Matrix jac_;
  PhiFunctions phi_;
};

}  // namespace softmpc::core
