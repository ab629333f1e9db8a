// The compiled dynamics backend (softmpc/model/backends/compiled.py wraps it).
//
// CurvatureDynamics pulls Pinocchio's rigid dynamics back into curvature space (eq. (2)):
//
//     M(q) = Jᵀ B(ξ) J                         B from CRBA
//     h(q, q̇) = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q
//
// with ξ = m(q) of eqs. (4)-(5). In Python every evaluation pays NumPy's per-call overhead
// around Pinocchio's two ~1 µs calls; this file does the same arithmetic in one C++ call,
// through Pinocchio's own C++ crba and rnea (header-only templates, nothing linked).
//
// The rigid model is not re-derived here: it is rebuilt joint by joint from the Pinocchio
// model that dynamics.py loaded from the generated URDF (joint types, axes, placements,
// inertias and gravity are passed in), so both backends evaluate the same robot. The
// half-sinc series coefficients and threshold come from softmpc.model.half_sinc for the
// same reason. tests/test_backends.py checks every entry point against the NumPy backend.
//
// Also here, the integrators' fast paths (softmpc/sim/integrators/): advance_dp5, a whole
// control period of fixed Dormand-Prince 5 substeps with a held input (dp5.py's tableau),
// with the divergence check of integrators/base.py's check_state after every substep; and
// advance_exprb43, a whole control period of the exponential Rosenbrock method exprb43 with
// the error control of exprb43.py (substeps doubled until every substep's error estimate of
// q is within the tolerance), the same step as exprb43.py's exponential_rosenbrock4_step
// with finite_difference_jacobian. Its φ matrices are computed here by an eigendecomposition
// or a Taylor exponential of the augmented matrix (exprb43.py takes SciPy's expm of it);
// the module's phi_functions exposes them for the tests. tests/test_integrator_backends.py
// checks the periods against the NumPy paths, tests/test_integrators.py the φ matrices.
//
// Both period integrators advance the plant x = (q, q̇, z) of an arm driven by an actuator
// (class ActuatorModel, exposed as Actuator: a kind and its parameters per chamber, from the
// Python actuator's core_parameters()): the pressure lag, the ideal pressure source and the
// valve-fed chamber of softmpc/model/actuators/, the same formulas; without one, the ideal
// torque u = τ. tests/test_actuated_core.py checks them against the Python classes.

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/rnea-derivatives.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#include "pinocchio/multibody.hpp"

namespace py = pybind11;

namespace {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using Complex = std::complex<double>;
using ComplexMatrix = Eigen::MatrixXcd;
using ComplexVector = Eigen::VectorXcd;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

constexpr int kJointsPerSegment = 4;  // R P P R per segment (softmpc.model.mapping)

// Status codes of the period integrators (softmpc.model.backends.PeriodStatus mirrors them;
// the integrators turn them into SimulationDiverged).
constexpr int kOk = 0;
constexpr int kOutOfRange = 1;       // non-finite state, or |q| or |q̇| beyond the bounds
constexpr int kNotPositiveDefinite = 2;  // M(q) not positive definite at a stage
constexpr int kAboveTolerance = 3;  // advance_exprb43: still above tolerance at max substeps

// The Dormand-Prince 5(4) tableau, fifth-order solution (softmpc/sim/integrators/dp5.py).
constexpr double kC2 = 1.0 / 5.0, kC3 = 3.0 / 10.0, kC4 = 4.0 / 5.0, kC5 = 8.0 / 9.0;
constexpr double kA21 = 1.0 / 5.0;
constexpr double kA31 = 3.0 / 40.0, kA32 = 9.0 / 40.0;
constexpr double kA41 = 44.0 / 45.0, kA42 = -56.0 / 15.0, kA43 = 32.0 / 9.0;
constexpr double kA51 = 19372.0 / 6561.0, kA52 = -25360.0 / 2187.0, kA53 = 64448.0 / 6561.0,
                 kA54 = -212.0 / 729.0;
constexpr double kA61 = 9017.0 / 3168.0, kA62 = -355.0 / 33.0, kA63 = 46732.0 / 5247.0,
                 kA64 = 49.0 / 176.0, kA65 = -5103.0 / 18656.0;
constexpr double kB1 = 35.0 / 384.0, kB3 = 500.0 / 1113.0, kB4 = 125.0 / 192.0,
                 kB5 = -2187.0 / 6784.0, kB6 = 11.0 / 84.0;

// exprb43's constants (softmpc/sim/integrators/exprb43.py): φ0..φ4 blocks of the augmented
// matrix, its Taylor exponential, the eigenvector-condition switch and the scalar series
// radius.
constexpr int kPhiBlocks = 5;
constexpr int kTaylorDegree = 12;
constexpr double kTaylorNorm = 0.25;
constexpr double kEigenvectorCondition = 1e6;
constexpr double kSeriesRadius = 0.5;
constexpr double kRelativeStep = 1.5e-8;  // finite_difference_jacobian's default

double inverse_factorial(int k) {
  double value = 1.0;
  for (int i = 2; i <= k; ++i) value *= i;
  return 1.0 / value;
}

// φ1(z), φ3(z), φ4(z) of one complex z: a Taylor series near 0, else the recurrence.
void phi_scalars(Complex z, Complex& p1, Complex& p3, Complex& p4) {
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

// |x_i| <= bound for every entry (false for NaN, unlike a maxCoeff that may skip it).
bool all_within(const Eigen::Ref<const Vector>& x, double bound) {
  for (Eigen::Index i = 0; i < x.size(); ++i)
    if (!(std::abs(x[i]) <= bound)) return false;
  return true;
}

// The divergence check of both period integrators (softmpc.sim.integrators.base.check_state):
// x = (q, q̇, z), q and q̇ with n entries each, is finite with every |q_i| <= q_bound and
// |q̇_i| <= dq_bound.
bool in_range(const Eigen::Ref<const Vector>& x, Eigen::Index n, double q_bound,
              double dq_bound) {
  return all_within(x.head(n), q_bound) && all_within(x.segment(n, n), dq_bound) &&
         x.tail(x.size() - 2 * n).allFinite();
}

double horner(const std::vector<double>& coefficients, double u) {
  double result = coefficients.front();
  for (std::size_t i = 1; i < coefficients.size(); ++i) result = result * u + coefficients[i];
  return result;
}

pinocchio::JointModel make_joint(const std::string& kind, const Eigen::Vector3d& axis) {
  if (kind == "JointModelRevoluteUnaligned") return pinocchio::JointModelRevoluteUnaligned(axis);
  if (kind == "JointModelPrismaticUnaligned") return pinocchio::JointModelPrismaticUnaligned(axis);
  if (kind == "JointModelRX") return pinocchio::JointModelRX();
  if (kind == "JointModelRY") return pinocchio::JointModelRY();
  if (kind == "JointModelRZ") return pinocchio::JointModelRZ();
  if (kind == "JointModelPX") return pinocchio::JointModelPX();
  if (kind == "JointModelPY") return pinocchio::JointModelPY();
  if (kind == "JointModelPZ") return pinocchio::JointModelPZ();
  throw std::invalid_argument("joint type must be a 1-DOF revolute or prismatic joint, got " +
                              kind);
}

const double* vector_data(const Array& value, py::ssize_t size, const char* name) {
  if (value.ndim() != 1 || value.shape(0) != size)
    throw std::invalid_argument(std::string(name) + " must have shape (" +
                                std::to_string(size) + ",)");
  return value.data();
}

// φ1(hA/2), φ1(hA), φ3(hA), φ4(hA) of a real square matrix A, exprb43's matrices (the
// same as softmpc.sim.integrators.exprb43.phi_functions, by other routes).
struct PhiFunctions {
  Matrix half_phi1, phi1, phi3, phi4;
  bool augmented = false;  // whether the last compute() took the augmented route

  // By the eigendecomposition when its eigenvectors are well conditioned (and not
  // `force_augmented`), else by the augmented matrix exponential.
  void compute(const Matrix& A, double h, bool force_augmented = false) {
    const int d = static_cast<int>(A.rows());
    augmented = false;
    if (!A.allFinite()) {  // NaN φ's: the step's state is NaN and fails the range check
      for (Matrix* m : {&half_phi1, &phi1, &phi3, &phi4})
        m->setConstant(d, d, std::numeric_limits<double>::quiet_NaN());
      return;
    }
    if (!force_augmented) eigen_.compute(A, true);
    if (!force_augmented && eigen_.info() == Eigen::Success) {
      const ComplexMatrix V = eigen_.eigenvectors();
      const ComplexVector& lambda = eigen_.eigenvalues();
      lu_.compute(V);
      const ComplexMatrix V_inv = lu_.inverse();
      const double condition = V.cwiseAbs().colwise().sum().maxCoeff() *
                               V_inv.cwiseAbs().colwise().sum().maxCoeff();
      if (V_inv.allFinite() && std::isfinite(condition) && condition < kEigenvectorCondition) {
        ComplexVector s[4];
        for (auto& v : s) v.resize(d);
        int j = 0;
        while (j < d) {
          Complex unused3, unused4;
          phi_scalars(0.5 * h * lambda[j], s[0][j], unused3, unused4);
          phi_scalars(h * lambda[j], s[1][j], s[2][j], s[3][j]);
          if (lambda[j].imag() != 0.0 && j + 1 < d) {  // the conjugate: conjugate φ's
            for (auto& v : s) v[j + 1] = std::conj(v[j]);
            j += 2;
          } else {
            j += 1;
          }
        }
        Matrix* out[4] = {&half_phi1, &phi1, &phi3, &phi4};
        for (int i = 0; i < 4; ++i) *out[i] = ((V * s[i].asDiagonal()) * V_inv).real();
        return;
      }
    }
    augmented = true;
    by_augmented_exponential(A, h);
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
  Eigen::PartialPivLU<ComplexMatrix> lu_;
};

// An actuator the period integrators can drive (softmpc.model.actuators; the Python classes
// are the reference, tests/test_actuated_core.py compares the two). The plant's state is
// x = (q, q̇, z) with z the actuator's own state; with none (the ideal torque, u = τ) the
// integrators take a null ActuatorModel. Its parameters, one per chamber (or per segment),
// come from the actuator's core_parameters() through softmpc.model.plant.Plant.
enum class ActuatorKind { kPressureLag, kPressureSource, kValveChamber };

class ActuatorModel {
 public:
  // kind: "pressure_lag" (gain, gain_q per segment; p_min, p_max, tau_up, tau_down per
  // chamber, n or 2n of them: one-sided or antagonistic), "pressure_source" (the same
  // without a lag: the chambers' pressure is the clipped command, no state) or
  // "valve_chamber" (gain, flow_scale, critical_ratio, supply, volume, volume_slope,
  // polytropic_index, gas_rt, atmosphere, each per segment; see valve_chamber.py).
  ActuatorModel(const std::string& kind, int n, const std::vector<Vector>& parameters) : n_(n) {
    if (n < 1) throw std::invalid_argument("n must be >= 1, got " + std::to_string(n));
    std::size_t expected = 0;
    if (kind == "pressure_lag" || kind == "pressure_source") {
      kind_ = kind == "pressure_lag" ? ActuatorKind::kPressureLag : ActuatorKind::kPressureSource;
      expected = 6;
    } else if (kind == "valve_chamber") {
      kind_ = ActuatorKind::kValveChamber;
      expected = 9;
    } else {
      throw std::invalid_argument(
          "actuator kind must be pressure_lag, pressure_source or valve_chamber, got " + kind);
    }
    if (parameters.size() != expected)
      throw std::invalid_argument(kind + " takes " + std::to_string(expected) +
                                  " parameter arrays, got " + std::to_string(parameters.size()));
    params_ = parameters;
    inputs_ = n;
    if (kind_ != ActuatorKind::kValveChamber) {
      inputs_ = static_cast<int>(params_[2].size());
      if (inputs_ != n && inputs_ != 2 * n)
        throw std::invalid_argument("p_min must have n or 2n entries (one per chamber), got " +
                                    std::to_string(inputs_));
    }
    for (std::size_t i = 0; i < params_.size(); ++i) {
      const auto size = static_cast<int>(params_[i].size());
      const bool per_segment = kind_ == ActuatorKind::kValveChamber || i < 2;
      const int want = per_segment ? n : inputs_;
      if (size != want)
        throw std::invalid_argument(kind + " parameter " + std::to_string(i) + " must have " +
                                    std::to_string(want) + " entries, got " +
                                    std::to_string(size));
    }
    states_ = kind_ == ActuatorKind::kPressureSource ? 0 : inputs_;
    pressure_.setZero(inputs_);
  }

  int n() const { return n_; }
  int n_states() const { return states_; }
  int n_inputs() const { return inputs_; }

  // τ(q, z, u) [N·m] into tau (n entries).
  void torque(const double* q, const double* z, const double* u, double* tau) {
    const Vector& g = params_[0];
    if (kind_ == ActuatorKind::kValveChamber) {  // τ = g · (p − p_atm)
      for (int i = 0; i < n_; ++i) tau[i] = g[i] * z[i];
      return;
    }
    const Vector& g_q = params_[1];
    const double* p = z;  // the chambers' pressures: z, or p_cmd without a lag
    if (kind_ == ActuatorKind::kPressureSource) {
      command(u, pressure_.data());
      p = pressure_.data();
    }
    for (int i = 0; i < n_; ++i) {
      const double gain = g[i] + g_q[i] * q[i];
      tau[i] = inputs_ == n_ ? gain * p[i] : gain * (p[i] - p[n_ + i]);
    }
  }

  // ż(q, q̇, z, u) into dz (n_states() entries).
  void state_derivative(const double* q, const double* dq, const double* z, const double* u,
                        double* dz) {
    if (kind_ == ActuatorKind::kPressureSource) return;
    if (kind_ == ActuatorKind::kPressureLag) {  // ṗ = (p_cmd − p) / T, T_up or T_down
      const Vector &tau_up = params_[4], &tau_down = params_[5];
      command(u, pressure_.data());
      for (int i = 0; i < inputs_; ++i) {
        const double error = pressure_[i] - z[i];
        dz[i] = error / (error > 0.0 ? tau_up[i] : tau_down[i]);
      }
      return;
    }
    // ISO 6358 flow into a polytropic chamber: ṗ = (n / V) (R T ṁ − p V̇).
    const Vector &scale = params_[1], &ratio = params_[2], &supply = params_[3],
                 &volume = params_[4], &slope = params_[5], &index = params_[6],
                 &gas_rt = params_[7], &atmosphere = params_[8];
    for (int i = 0; i < n_; ++i) {
      const double p = z[i] + atmosphere[i];
      const double other = u[i] > 0.0 ? supply[i] : atmosphere[i];
      const double upstream = std::max(other, p), downstream = std::min(other, p);
      const double r = downstream / upstream;
      const double x = std::clamp((r - ratio[i]) / (1.0 - ratio[i]), 0.0, 1.0);
      const double phi = std::sqrt(1.0 - x * x);
      const double sign = (other > p) - (other < p);
      const double mass_flow = std::abs(u[i]) * sign * scale[i] * upstream * phi;
      const double dV = slope[i] * dq[i];
      const double rt_mdot = gas_rt[i] * mass_flow;
      dz[i] = index[i] / (volume[i] + slope[i] * q[i]) * (rt_mdot - p * dV);
    }
  }

 private:
  // p_cmd = clip(u, p_min, p_max) [Pa] per chamber.
  void command(const double* u, double* out) const {
    const Vector &p_min = params_[2], &p_max = params_[3];
    for (int i = 0; i < inputs_; ++i) out[i] = std::min(std::max(u[i], p_min[i]), p_max[i]);
  }

  ActuatorKind kind_;
  int n_, inputs_, states_;
  std::vector<Vector> params_;
  Vector pressure_;
};

class DynamicsCore {
 public:
  // joints: (type name, axis, parent index, placement rotation, placement translation,
  //          mass, lever, rotational inertia) per joint of the rigid model, in order.
  using JointSpec = std::tuple<std::string, Eigen::Vector3d, int, Eigen::Matrix3d,
                               Eigen::Vector3d, double, Eigen::Vector3d, Eigen::Matrix3d>;

  DynamicsCore(const std::vector<JointSpec>& joints, const Eigen::Vector3d& gravity,
               const Vector& lengths, const Vector& stiffness, const Vector& damping,
               std::vector<double> s_series, std::vector<double> ds_series,
               std::vector<double> d2s_series, double series_threshold)
      : n_(static_cast<int>(lengths.size())),
        lengths_(lengths),
        stiffness_(stiffness),
        damping_(damping),
        s_series_(std::move(s_series)),
        ds_series_(std::move(ds_series)),
        d2s_series_(std::move(d2s_series)),
        threshold_(series_threshold) {
    if (static_cast<int>(joints.size()) != kJointsPerSegment * n_)
      throw std::invalid_argument("the rigid model must have 4 joints per segment, got " +
                                  std::to_string(joints.size()) + " joints for " +
                                  std::to_string(n_) + " segments");
    for (const auto& [kind, axis, parent, rotation, translation, mass, lever, inertia] :
         joints) {
      const auto id = model_.addJoint(static_cast<pinocchio::JointIndex>(parent),
                                      make_joint(kind, axis), pinocchio::SE3(rotation, translation),
                                      kind + "_" + std::to_string(model_.njoints));
      model_.appendBodyToJoint(id, pinocchio::Inertia(mass, lever, inertia));
    }
    model_.gravity.linear(gravity);
    data_ = pinocchio::Data(model_);
    const int nxi = kJointsPerSegment * n_;
    xi_.setZero(nxi);
    dxi_.setZero(nxi);
    acc_.setZero(nxi);
    segment_jacobian_.setZero(kJointsPerSegment, n_);
    mass_.setZero(n_, n_);
    bias_.setZero(n_);
    rhs_.setZero(n_);
    tau_.setZero(n_);
    tip_jacobian_.setZero(6, nxi);
    rigid_force_.setZero(nxi);
    stage_q_.setZero(n_);
    djac_.setZero(kJointsPerSegment, n_);
    dacc_.setZero(kJointsPerSegment, n_);
    ddxi_.setZero(nxi);
    rigid_mass_.setZero(nxi, nxi);
    rnea_dq_.setZero(nxi, nxi);
    rnea_dv_.setZero(nxi, nxi);
    rnea_da_.setZero(nxi, nxi);
    id_dq_.setZero(n_, n_);
    id_ddq_.setZero(n_, n_);
    // d³s/dq³ = 2q P'(q²) below the threshold, P the polynomial of the d²s/dq² series
    // (highest power first), differentiated as softmpc.model.half_sinc does.
    const int degree = static_cast<int>(d2s_series_.size()) - 1;
    for (int k = 0; k < degree; ++k) d3s_series_.push_back(2.0 * (degree - k) * d2s_series_[k]);
    drive(nullptr);
  }

  int n() const { return n_; }

  // What a stage shares with the last evaluation (the exprb43 Jacobian's columns: a step of
  // q̇ leaves M(q), one of z leaves M(q) and h(q, q̇) as they were), so that it is not
  // computed again: the same arithmetic, fewer operations.
  enum class Shared { kNothing, kMass, kMassAndBias };

  // M(q) into mass_ (unless `shared` says it is the last one's), h(q, q̇) into bias_.
  // Eqs. (4)-(5) and the module comment's pull-back.
  void evaluate(const double* q, const double* dq, Shared shared = Shared::kNothing) {
    for (int i = 0; i < n_; ++i) {
      double s, ds, d2s;
      half_sinc(q[i], s, ds, d2s);
      const double L = lengths_[i];
      const int r = kJointsPerSegment * i;
      const double chord = L * s, slope = L * ds, curvature = L * d2s * dq[i] * dq[i];
      xi_.segment<4>(r) << 0.5 * q[i], chord, chord, 0.5 * q[i];
      segment_jacobian_.col(i) << 0.5, slope, slope, 0.5;
      dxi_.segment<4>(r) << 0.5 * dq[i], slope * dq[i], slope * dq[i], 0.5 * dq[i];
      acc_.segment<4>(r) << 0.0, curvature, curvature, 0.0;
    }
    if (shared == Shared::kNothing) assemble_mass();
    pinocchio::rnea(model_, data_, xi_, dxi_, acc_);
    for (int a = 0; a < n_; ++a)
      bias_[a] = segment_jacobian_.col(a).dot(data_.tau.segment<4>(kJointsPerSegment * a)) +
                 damping_[a] * dq[a] + stiffness_[a] * q[a];
  }

  // M = Jᵀ B J into mass_ at the ξ and J of the mapping evaluate() just computed.
  void assemble_mass() {
    // J is block diagonal, one 4-vector j_a per segment, so M_ab = j_aᵀ B_ab j_b over the
    // 4 x 4 blocks of B (half the multiply-adds of the dense Jᵀ B J for two segments, and M
    // exactly symmetric). crba fills B's upper triangle: blocks with a < b lie in it, and
    // the diagonal blocks are read through their upper triangle.
    pinocchio::crba(model_, data_, xi_);
    const auto& B = data_.M;
    for (int a = 0; a < n_; ++a) {
      const Eigen::Vector4d ja = segment_jacobian_.col(a);
      const Eigen::Matrix4d diagonal =
          B.block<4, 4>(kJointsPerSegment * a, kJointsPerSegment * a)
              .selfadjointView<Eigen::Upper>();
      mass_(a, a) = ja.dot(diagonal * ja);
      for (int b = a + 1; b < n_; ++b) {
        const Eigen::Vector4d jb = segment_jacobian_.col(b);
        mass_(a, b) = mass_(b, a) =
            ja.dot(B.block<4, 4>(kJointsPerSegment * a, kJointsPerSegment * b) * jb);
      }
    }
  }

  // J_tipᵀ f of eq. (2) added to rhs_, for the planar tip force f (f_x, f_y) [N] at the
  // ξ of the last evaluate(). The tip is the origin of the chain's last joint (the RPPR
  // equivalence keeps tip position and orientation), so J_tip = [x, y rows of that joint's
  // world-aligned linear Jacobian] J; tests check it against kinematics.tip_jacobian.
  void add_tip_force(const double* f) {
    const auto tip = static_cast<pinocchio::JointIndex>(model_.njoints - 1);
    tip_jacobian_.setZero();
    pinocchio::computeJointJacobian(model_, data_, xi_, tip, tip_jacobian_);
    // The tip joint's orientation from the joint placements that rnea just computed (no
    // algorithm above fills data_.oMi).
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
    for (auto i = tip; i > 0; i = model_.parents[i])
      rotation = data_.liMi[i].rotation() * rotation;
    // Generalized force on ξ: (R J_local_linear)ᵀ (f_x, f_y, 0).
    const Eigen::Vector3d force = rotation.transpose() * Eigen::Vector3d(f[0], f[1], 0.0);
    rigid_force_.noalias() = tip_jacobian_.topRows<3>().transpose() * force;
    for (int a = 0; a < n_; ++a)
      rhs_[a] += segment_jacobian_.col(a).dot(rigid_force_.segment<4>(kJointsPerSegment * a));
  }

  // q̈ = M⁻¹ (τ + J_tipᵀ f − h) into out (f: force_, the current stage's tip force, if
  // set); false if M is not positive definite (or not finite). `shared`: what the last
  // evaluation, which succeeded, had in common with this one (M, its factorisation, h).
  bool forward(const double* q, const double* dq, const double* tau, double* out,
               Shared shared = Shared::kNothing) {
    if (shared != Shared::kMassAndBias) evaluate(q, dq, shared);
    for (int i = 0; i < n_; ++i) rhs_[i] = tau[i] - bias_[i];
    if (force_ != nullptr) add_tip_force(force_);
    if (shared == Shared::kNothing) cholesky_.compute(mass_);
    if (cholesky_.info() != Eigen::Success) return false;
    Eigen::Map<Vector>(out, n_) = cholesky_.solve(rhs_);
    return true;
  }

  // q̈ = M⁻¹ (τ − h) and its Jacobians ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ = M⁻¹ (softmpc/model/
  // derivatives.py, docs/derivatives.md): the inverse dynamics ID = Jᵀ r(ξ, ξ̇, ξ̈) + D q̇ + K q
  // differentiated through the mapping at the solution q̈, with Pinocchio's RNEA derivatives
  // ∂r/∂ξ, ∂r/∂ξ̇ at ξ̈ = J q̈ + J̇ q̇ and B from the CRBA; ∂q̈/∂(q, q̇) = −M⁻¹ ∂ID/∂(q, q̇).
  // False if M is not positive definite.
  bool forward_derivatives(const double* q, const double* dq, const double* tau, double* ddq,
                           Matrix& d_q, Matrix& d_dq, Matrix& d_tau) {
    const auto finite = [this](const double* v) {
      return Eigen::Map<const Vector>(v, n_).allFinite();
    };
    if (!(finite(q) && finite(dq) && finite(tau))) {  // NaN out, as the NumPy reference
      const double nan = std::numeric_limits<double>::quiet_NaN();
      std::fill_n(ddq, n_, nan);
      d_q.setConstant(nan);
      d_dq.setConstant(nan);
      d_tau.setConstant(nan);
      return true;
    }
    evaluate(q, dq);
    rigid_mass_ = data_.M.selfadjointView<Eigen::Upper>();  // crba fills the upper triangle
    cholesky_.compute(mass_);
    if (cholesky_.info() != Eigen::Success || !mass_.allFinite()) return false;
    Eigen::Map<const Vector> tau_v(tau, n_);
    Eigen::Map<Vector> ddq_v(ddq, n_);
    ddq_v = cholesky_.solve(tau_v - bias_);
    for (int i = 0; i < n_; ++i) {
      double s, ds, d2s;
      half_sinc(q[i], s, ds, d2s);
      const double L = lengths_[i], bend = L * d2s, third = L * half_sinc_third(q[i]) * dq[i] * dq[i];
      djac_.col(i) << 0.0, bend, bend, 0.0;
      dacc_.col(i) << 0.0, third, third, 0.0;
      ddxi_.segment<4>(kJointsPerSegment * i) =
          segment_jacobian_.col(i) * ddq[i] + acc_.segment<4>(kJointsPerSegment * i);
    }
    rnea_dq_.setZero();
    rnea_dv_.setZero();
    rnea_da_.setZero();
    pinocchio::computeRNEADerivatives(model_, data_, xi_, dxi_, ddxi_, rnea_dq_, rnea_dv_,
                                      rnea_da_);
    for (int b = 0; b < n_; ++b) {
      const int cb = kJointsPerSegment * b;
      const Eigen::Vector4d jb = segment_jacobian_.col(b);
      const Eigen::Vector4d vb = djac_.col(b) * dq[b];             // ∂ξ̇/∂q_b
      const Eigen::Vector4d wb = djac_.col(b) * ddq[b] + dacc_.col(b);  // ∂ξ̈/∂q_b
      for (int a = 0; a < n_; ++a) {
        const int ca = kJointsPerSegment * a;
        const Eigen::Vector4d ja = segment_jacobian_.col(a);
        const auto Rq = rnea_dq_.block<4, 4>(ca, cb);
        const auto Rv = rnea_dv_.block<4, 4>(ca, cb);
        const auto Bab = rigid_mass_.block<4, 4>(ca, cb);
        id_dq_(a, b) = ja.dot(Rq * jb + Rv * vb + Bab * wb);
        id_ddq_(a, b) = ja.dot(Rv * jb + Bab * (2.0 * vb));
      }
      id_dq_(b, b) += djac_.col(b).dot(data_.tau.segment<4>(cb)) + stiffness_[b];
      id_ddq_(b, b) += damping_[b];
    }
    d_tau = cholesky_.solve(Matrix::Identity(n_, n_));
    d_tau = 0.5 * (d_tau + d_tau.transpose()).eval();
    d_q = -cholesky_.solve(id_dq_);
    d_dq = -cholesky_.solve(id_ddq_);
    return true;
  }

  // forward with an explicit tip force (or none): the Python binding's entry point.
  bool forward_with(const double* q, const double* dq, const double* tau, const double* f,
                    double* out) {
    force_ = f;
    const bool ok = forward(q, dq, tau, out);
    force_ = nullptr;
    return ok;
  }

  // ẋ = (q̇, q̈, ż) at x = (q, q̇, z) under the held command u: τ = u without an actuator
  // (the ideal torque), else τ(q, z, u) and ż of the actuator set by drive().
  bool state_derivative(const Vector& x, const double* u, Vector& dx,
                        Shared shared = Shared::kNothing) {
    const double *q = x.data(), *dq = x.data() + n_;
    dx.head(n_) = x.segment(n_, n_);
    if (actuator_ == nullptr) return forward(q, dq, u, dx.data() + n_, shared);
    const double* z = x.data() + 2 * n_;
    actuator_->torque(q, z, u, tau_.data());
    if (!forward(q, dq, tau_.data(), dx.data() + n_, shared)) return false;
    actuator_->state_derivative(q, dq, z, u, dx.data() + 2 * n_);
    return true;
  }

  // The plant the period integrators advance: the arm driven by `actuator` (null: the ideal
  // torque), with state x of 2n + n_states() entries; sizes the work space for it. Every
  // advance_* call sets it first (the pointer is not read between calls).
  void drive(ActuatorModel* actuator) {
    if (actuator != nullptr && actuator->n() != n_)
      throw std::invalid_argument("the actuator is for " + std::to_string(actuator->n()) +
                                  " segments, the arm has " + std::to_string(n_));
    actuator_ = actuator;
    const int d = state_size();
    if (fx_.size() == d) return;
    for (int i = 0; i < 7; ++i) stage_[i].setZero(d);
    for (Vector* v : {&fx_, &shifted_, &column_, &u2_, &u3_, &d2_, &d3_, &linear_, &error_,
                      &step_start_, &next_})
      v->setZero(d);
    jac_.setZero(d, d);
  }

  // Size of the state x of the plant drive() set: 2n + the actuator's n_states().
  int state_size() const {
    return 2 * n_ + (actuator_ == nullptr ? 0 : actuator_->n_states());
  }

  // Size of the command u of that plant: n torques, or the actuator's n_inputs().
  int input_size() const { return actuator_ == nullptr ? n_ : actuator_->n_inputs(); }

  // `substeps` fixed DP5 steps of size h from x (in place) with the command u held.
  // `forces`: null, or the tip force (f_x, f_y) [N] at each stage, 6 per substep in order
  // (2 * 6 * substeps values). Returns (status, index of the failing substep or -1); on failure x
  // holds the state of the failure: the state after the substep for kOutOfRange, before it
  // for kNotPositiveDefinite.
  std::pair<int, int> advance_dp5(double* state, const double* u, double h, int substeps,
                                  double q_bound, double dq_bound,
                                  const double* forces = nullptr) {
    Eigen::Map<Vector> x(state, state_size());
    Vector& y = stage_[6];
    auto& k = stage_;
    const auto stage = [&](int j, int i, const Vector& at, Vector& dx) {
      force_ = forces == nullptr ? nullptr : forces + 2 * (6 * j + i);
      const bool ok = state_derivative(at, u, dx);
      force_ = nullptr;
      return ok;
    };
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
      if (!in_range(x, n_, q_bound, dq_bound)) return {kOutOfRange, j};
    }
    return {kOk, -1};
  }

  // One control period of exprb43 from x (in place) with the command u held: `substeps` (at least 1)
  // substeps of dt / substeps, doubled while a substep's error estimate of q exceeds
  // `tolerance`, as exprb43.py's NumPy path. Returns (status, substeps of
  // the last pass, index of the failing substep or -1). On failure x holds the state the
  // NumPy path reports: before the substep for kNotPositiveDefinite (and stage_q() the q
  // at which M failed), after it for kOutOfRange and kAboveTolerance.
  std::tuple<int, int, int> advance_exprb43(double* state, const double* u, double dt,
                                            int substeps, double tolerance, int max_substeps,
                                            double q_bound, double dq_bound) {
    Eigen::Map<Vector> x(state, state_size());
    substeps = std::max(substeps, 1);
    Vector& y = step_start_;
    while (true) {
      const double h = dt / substeps;
      y = x;
      bool accepted = true;
      int j = 0;
      for (; j < substeps; ++j) {
        if (!exprb43_step(y, u, h, next_, error_)) {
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

  // One exprb43 step of size h from x (exprb43.py's exponential_rosenbrock4_step with the
  // Jacobian of its NumPy path): the state after it into x1, the error estimate into error.
  // False if M(q) is not positive definite at a stage (its q in stage_q_).
  bool exprb43_step(const Vector& x, const double* u, double h, Vector& x1, Vector& error) {
    if (!derivative_at(x, u, fx_)) return false;
    if (!jacobian(x, u)) return false;
    phi_.compute(jac_, h);
    const Matrix &half_phi1 = phi_.half_phi1, &phi1 = phi_.phi1, &phi3 = phi_.phi3,
                 &phi4 = phi_.phi4;
    u2_ = x + (0.5 * h) * (half_phi1 * fx_);
    if (!derivative_at(u2_, u, d2_)) return false;
    d2_ = d2_ - fx_ - jac_ * (u2_ - x);
    linear_ = x + h * (phi1 * fx_);
    u3_ = linear_ + h * (phi1 * d2_);
    if (!derivative_at(u3_, u, d3_)) return false;
    d3_ = d3_ - fx_ - jac_ * (u3_ - x);
    error = h * (phi4 * (12.0 * d3_ - 48.0 * d2_));
    x1 = linear_ + h * (phi3 * (16.0 * d2_ - 2.0 * d3_)) + error;
    return true;
  }

  const Vector& stage_q() const { return stage_q_; }

  const Matrix& mass() const { return mass_; }
  const Vector& bias() const { return bias_; }

 private:
  // ẋ at a stage; on failure its q goes to stage_q_ (the divergence message names it).
  bool derivative_at(const Vector& x, const double* u, Vector& dx,
                     Shared shared = Shared::kNothing) {
    if (state_derivative(x, u, dx, shared)) return true;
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

  // s(q) = sin(q/2)/q and its first two derivatives (softmpc.model.half_sinc).
  void half_sinc(double q, double& s, double& ds, double& d2s) const {
    if (-threshold_ < q && q < threshold_) {
      const double u = q * q;
      s = horner(s_series_, u);
      ds = q * horner(ds_series_, u);
      d2s = horner(d2s_series_, u);
      return;
    }
    const double sn = std::sin(0.5 * q), cs = std::cos(0.5 * q);
    s = sn / q;
    ds = cs / (2.0 * q) - sn / (q * q);
    d2s = -sn / (4.0 * q) - cs / (q * q) + 2.0 * sn / (q * q * q);
  }

  // d³s/dq³ (softmpc.model.half_sinc.half_sinc_third).
  double half_sinc_third(double q) const {
    if (-threshold_ < q && q < threshold_) return q * horner(d3s_series_, q * q);
    const double sn = std::sin(0.5 * q), cs = std::cos(0.5 * q), q2 = q * q;
    return -cs / (8.0 * q) + 0.75 * sn / q2 + 3.0 * cs / (q2 * q) - 6.0 * sn / (q2 * q2);
  }

  int n_;
  Vector lengths_, stiffness_, damping_;
  std::vector<double> s_series_, ds_series_, d2s_series_, d3s_series_;
  double threshold_;
  pinocchio::Model model_;
  pinocchio::Data data_;
  Vector xi_, dxi_, acc_, bias_, rhs_, tau_;
  ActuatorModel* actuator_ = nullptr;  // the plant's actuator (drive()), or the ideal torque
  Eigen::Matrix<double, 4, Eigen::Dynamic> segment_jacobian_;  // j_a per column
  Matrix mass_;
  Eigen::LLT<Matrix> cholesky_;
  Vector stage_[7];
  const double* force_ = nullptr;  // the current stage's tip force (2,) [N], or none
  pinocchio::Data::Matrix6x tip_jacobian_;
  Vector rigid_force_;
  // exprb43's work space.
  Vector fx_, shifted_, column_, u2_, u3_, d2_, d3_, linear_, error_, step_start_, next_,
      stage_q_;
  Matrix jac_;
  PhiFunctions phi_;
  // forward_derivatives' work space: the mapping's second-order terms per segment, ξ̈, the
  // full rigid B, the RNEA derivatives and ∂ID/∂q, ∂ID/∂q̇.
  Eigen::Matrix<double, 4, Eigen::Dynamic> djac_, dacc_;
  Vector ddxi_;
  Matrix rigid_mass_, rnea_dq_, rnea_dv_, rnea_da_, id_dq_, id_ddq_;
};

}  // namespace

PYBIND11_MODULE(_dynamics_core, module) {
  module.doc() =
      "Compiled evaluation of CurvatureDynamics (see softmpc/model/_dynamics_core.cpp); used "
      "through softmpc.model.dynamics.CurvatureDynamics, not directly.";
  module.attr("OK") = kOk;
  module.attr("OUT_OF_RANGE") = kOutOfRange;
  module.attr("NOT_POSITIVE_DEFINITE") = kNotPositiveDefinite;
  module.attr("ABOVE_TOLERANCE") = kAboveTolerance;
  module.def(
      "phi_functions",
      [](const Matrix& A, double h, bool augmented) {
        if (A.rows() != A.cols() || A.rows() == 0)
          throw std::invalid_argument("A must be a non-empty square matrix");
        PhiFunctions phi;
        phi.compute(A, h, augmented);
        return py::make_tuple(phi.half_phi1, phi.phi1, phi.phi3, phi.phi4, phi.augmented);
      },
      py::arg("A"), py::arg("h"), py::arg("augmented") = false,
      "(φ1(hA/2), φ1(hA), φ3(hA), φ4(hA), augmented): exprb43's φ matrices as advance_exprb43 "
      "computes them; augmented=True forces the augmented-exponential route (for tests).");
  py::class_<DynamicsCore>(module, "DynamicsCore")
      .def(py::init<const std::vector<DynamicsCore::JointSpec>&, const Eigen::Vector3d&,
                    const Vector&, const Vector&, const Vector&, std::vector<double>,
                    std::vector<double>, std::vector<double>, double>(),
           py::arg("joints"), py::arg("gravity"), py::arg("lengths"), py::arg("stiffness"),
           py::arg("damping"), py::arg("s_series"), py::arg("ds_series"),
           py::arg("d2s_series"), py::arg("series_threshold"))
      .def_property_readonly("n", &DynamicsCore::n)
      .def(
          "mass_matrix_and_bias",
          [](DynamicsCore& core, const Array& q, const Array& dq) {
            const auto n = core.n();
            core.evaluate(vector_data(q, n, "q"), vector_data(dq, n, "dq"));
            py::array_t<double> mass({n, n});
            Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
                mass.mutable_data(), n, n) = core.mass();
            py::array_t<double> bias(n);
            Eigen::Map<Vector>(bias.mutable_data(), n) = core.bias();
            return py::make_tuple(mass, bias);
          },
          py::arg("q"), py::arg("dq"), "(M(q), h(q, q̇)) for float vectors of shape (n,).")
      .def(
          "forward",
          [](DynamicsCore& core, const Array& q, const Array& dq, const Array& tau,
             const std::optional<Array>& f_ext) {
            const auto n = core.n();
            py::array_t<double> out(n);
            const double* force = f_ext ? vector_data(*f_ext, 2, "f_ext") : nullptr;
            if (!core.forward_with(vector_data(q, n, "q"), vector_data(dq, n, "dq"),
                                   vector_data(tau, n, "tau"), force, out.mutable_data()))
              throw std::domain_error("M(q) is not positive definite");
            return out;
          },
          py::arg("q"), py::arg("dq"), py::arg("tau"), py::arg("f_ext") = py::none(),
          "q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h); ValueError if M is not positive definite.")
      .def(
          "forward_derivatives",
          [](DynamicsCore& core, const Array& q, const Array& dq, const Array& tau) {
            const auto n = core.n();
            py::array_t<double> ddq(n);
            Matrix d_q(n, n), d_dq(n, n), d_tau(n, n);
            if (!core.forward_derivatives(vector_data(q, n, "q"), vector_data(dq, n, "dq"),
                                          vector_data(tau, n, "tau"), ddq.mutable_data(), d_q,
                                          d_dq, d_tau))
              throw std::domain_error("M(q) is not positive definite");
            return py::make_tuple(ddq, d_q, d_dq, d_tau);
          },
          py::arg("q"), py::arg("dq"), py::arg("tau"),
          "(q̈, ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ); ValueError if M is not positive definite.")

      .def(
          "advance_dp5",
          [](DynamicsCore& core, const Array& x, const Array& u, double h, int substeps,
             double q_bound, double dq_bound, const std::optional<Array>& forces,
             ActuatorModel* actuator) {
            core.drive(actuator);
            const auto d = core.state_size();
            py::array_t<double> out(d);
            std::copy_n(vector_data(x, d, "x"), d, out.mutable_data());
            const double* u_data = vector_data(u, core.input_size(), "u");
            const double* force_data = nullptr;
            if (forces) {
              if (forces->ndim() != 2 || forces->shape(0) != 6 * substeps || forces->shape(1) != 2)
                throw std::invalid_argument("forces must have shape (" +
                                            std::to_string(6 * substeps) + ", 2)");
              force_data = forces->data();
            }
            double* state = out.mutable_data();
            std::pair<int, int> result;
            {
              py::gil_scoped_release release;
              result =
                  core.advance_dp5(state, u_data, h, substeps, q_bound, dq_bound, force_data);
            }
            return py::make_tuple(out, result.first, result.second);
          },
          py::arg("x"), py::arg("u"), py::arg("h"), py::arg("substeps"), py::arg("q_bound"),
          py::arg("dq_bound"), py::arg("forces") = py::none(), py::arg("actuator") = py::none(),
          "(x, status, substep): `substeps` DP5 steps of size h with the command u held and "
          "optionally a tip force per stage, shape (6 substeps, 2) [N]; x = (q, q̇, z) and u "
          "are the actuator's (None: the ideal torque, x = (q, q̇), u = τ; see the source).")
      .def(
          "advance_exprb43",
          [](DynamicsCore& core, const Array& x, const Array& u, double dt, int substeps,
             double tolerance, int max_substeps, double q_bound, double dq_bound,
             ActuatorModel* actuator) {
            core.drive(actuator);
            const auto n = core.n();
            const auto d = core.state_size();
            py::array_t<double> out(d);
            std::copy_n(vector_data(x, d, "x"), d, out.mutable_data());
            const double* u_data = vector_data(u, core.input_size(), "u");
            double* state = out.mutable_data();
            std::tuple<int, int, int> result;
            {
              py::gil_scoped_release release;
              result = core.advance_exprb43(state, u_data, dt, substeps, tolerance,
                                            max_substeps, q_bound, dq_bound);
            }
            py::array_t<double> stage_q(n);
            Eigen::Map<Vector>(stage_q.mutable_data(), n) = core.stage_q();
            return py::make_tuple(out, std::get<0>(result), std::get<1>(result),
                                  std::get<2>(result), stage_q);
          },
          py::arg("x"), py::arg("u"), py::arg("dt"), py::arg("substeps"),
          py::arg("tolerance"), py::arg("max_substeps"), py::arg("q_bound"),
          py::arg("dq_bound"), py::arg("actuator") = py::none(),
          "(x, status, substeps, substep, stage_q): one control period dt of exprb43 with the "
          "command u held and error-controlled substeps over the whole state x = (q, q̇, z) "
          "(actuator None: the ideal torque); substep is the failing one (-1 if OK), stage_q "
          "the q at which M(q) failed (NOT_POSITIVE_DEFINITE only; see the source).");
  py::class_<ActuatorModel>(module, "Actuator")
      .def(py::init<const std::string&, int, const std::vector<Vector>&>(), py::arg("kind"),
           py::arg("n"), py::arg("parameters"))
      .def_property_readonly("n_states", &ActuatorModel::n_states)
      .def_property_readonly("n_inputs", &ActuatorModel::n_inputs)
      .def(
          "torque",
          [](ActuatorModel& actuator, const Array& q, const Array& z, const Array& u) {
            const auto n = static_cast<py::ssize_t>(actuator.n());
            py::array_t<double> out(n);
            actuator.torque(vector_data(q, n, "q"), vector_data(z, actuator.n_states(), "z"),
                            vector_data(u, actuator.n_inputs(), "u"), out.mutable_data());
            return out;
          },
          py::arg("q"), py::arg("z"), py::arg("u"), "τ(q, z, u) [N·m], shape (n,).")
      .def(
          "state_derivative",
          [](ActuatorModel& actuator, const Array& q, const Array& dq, const Array& z,
             const Array& u) {
            const auto n = static_cast<py::ssize_t>(actuator.n());
            py::array_t<double> out(actuator.n_states());
            actuator.state_derivative(vector_data(q, n, "q"), vector_data(dq, n, "dq"),
                                      vector_data(z, actuator.n_states(), "z"),
                                      vector_data(u, actuator.n_inputs(), "u"),
                                      out.mutable_data());
            return out;
          },
          py::arg("q"), py::arg("dq"), py::arg("z"), py::arg("u"),
          "ż(q, q̇, z, u), shape (n_states,).");
}
