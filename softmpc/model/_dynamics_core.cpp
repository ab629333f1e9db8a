// The compiled core of softmpc's dynamics, bound to Python (softmpc/model/backends/
// compiled.py is its one adapter): the dynamics of a model in its coordinates q (rigid
// joints, then each arm's segment coordinates) pulled back from Pinocchio's C++ crba and
// rnea, their analytical derivatives, the actuators and the two period integrators that the
// integrators of softmpc/sim/integrators/ use as their fast path. One concept per header:
//
//   _core/common.hpp       numeric types, status codes, the divergence check
//   _core/half_sinc.hpp    s(q) = sin(q/2)/q, its series and closed forms
//   _core/layout.hpp       the coordinate layout and its mapping ξ = m(q), per segment kind
//   _core/rigid_model.hpp  the rigid robot rebuilt from the Python Pinocchio model
//   _core/dynamics.hpp     M(q), h(q, q̇), q̈ (eqs. (2)-(3)), the planar tip force
//   _core/derivatives.hpp  ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ (docs/derivatives.md)
//   _core/actuators.hpp    the pressure lag, the pressure source, the valve-fed chamber
//   _core/plant.hpp        the dynamics driven by an actuator: ẋ = (q̇, q̈, ż)
//   _core/dp5.hpp          advance_dp5: a control period of fixed DP5 substeps
//   _core/exprb43.hpp      advance_exprb43: a control period of error-controlled exprb43
//   _core/ekf.hpp          one EKF update (predict and correct) for the ideal torque input
//   _core/condensing.hpp   NonlinearMPC's condensed QP maps M_k = [c_k | E_k] (eq. (N6))
//   _core/controllers.hpp  the paper's MPC, the PID and computed torque (control laws)
//   _core/closed_loop.hpp  simulate's loop of a control law and a period integrator
//   _core/sensitivity.hpp  an implicit-midpoint rollout and its sensitivities ∂x/∂p
//   _core/batch.hpp        parallel_for: a batch of plants split across threads
//
// The Python code is the reference of each (the NumPy backend, the actuator classes, the
// integrators' NumPy paths, the EKF of softmpc/estimators/ekf.py, the controllers of
// softmpc/controllers/ and the loop of softmpc/sim/loop.py); tests/test_backends.py,
// test_hybrid.py, test_derivatives.py, test_actuated_core.py, test_integrator_backends.py,
// tests/controllers/test_compiled_laws.py and tests/sim/test_compiled_loop.py compare the two
// through the seams.

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <memory>
#include <optional>
#include <limits>
#include <set>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "_core/actuators.hpp"
#include "_core/closed_loop.hpp"
#include "_core/batch.hpp"
#include "_core/common.hpp"
#include "_core/condensing.hpp"
#include "_core/controllers.hpp"
#include "_core/derivatives.hpp"
#include "_core/dp5.hpp"
#include "_core/dynamics.hpp"
#include "_core/ekf.hpp"
#include "_core/exprb43.hpp"
#include "_core/half_sinc.hpp"
#include "_core/layout.hpp"
#include "_core/plant.hpp"
#include "_core/rigid_model.hpp"
#include "_core/sensitivity.hpp"

namespace py = pybind11;

namespace {

using softmpc::core::ActuatorModel;
using softmpc::core::Viscoelastic;
using softmpc::core::Matrix;
using softmpc::core::Vector;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

const double* vector_data(const Array& value, py::ssize_t size, const char* name) {
  if (value.ndim() != 1 || value.shape(0) != size)
    throw std::invalid_argument(std::string(name) + " must have shape (" +
                                std::to_string(size) + ",)");
  return value.data();
}

// What Python holds: the dynamics, their derivatives, the plant the period integrators
// advance and the integrators' work space (DynamicsCore in Python).
class Core {
 public:
  Core(const std::vector<softmpc::core::JointSpec>& joints, const Eigen::Vector3d& gravity,
       int rigid_joints, const std::vector<int>& kinds, const Vector& lengths,
       const Vector& stiffness, const Vector& damping, std::vector<double> s_series,
       std::vector<double> ds_series, std::vector<double> d2s_series, double series_threshold)
      : dynamics(joints, gravity,
                 softmpc::core::CoordinateLayout(
                     rigid_joints, kinds, lengths,
                     softmpc::core::HalfSinc(std::move(s_series), std::move(ds_series),
                                             std::move(d2s_series), series_threshold)),
                 stiffness, damping),
        derivatives(dynamics),
        plant(dynamics) {}
  Core(const Core&) = delete;
  Core& operator=(const Core&) = delete;

  softmpc::core::Dynamics dynamics;
  softmpc::core::Derivatives derivatives;
  softmpc::core::Plant plant;  // holds a reference to `dynamics`
  softmpc::core::Dp5 dp5;
  softmpc::core::Exprb43 exprb43;
  softmpc::core::ClosedLoop loop;  // simulate's compiled loop with this core as the plant
};

py::tuple mass_matrix_and_bias(Core& core, const Array& q, const Array& dq) {
  const auto n = core.dynamics.n();
  core.dynamics.evaluate(vector_data(q, n, "q"), vector_data(dq, n, "dq"));
  py::array_t<double> mass({n, n});
  Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      mass.mutable_data(), n, n) = core.dynamics.mass();
  py::array_t<double> bias(n);
  Eigen::Map<Vector>(bias.mutable_data(), n) = core.dynamics.bias();
  return py::make_tuple(mass, bias);
}

py::array_t<double> forward(Core& core, const Array& q, const Array& dq, const Array& tau,
                            const std::optional<Array>& f_ext) {
  const auto n = core.dynamics.n();
  py::array_t<double> out(n);
  const double* q_data = vector_data(q, n, "q");
  const double* dq_data = vector_data(dq, n, "dq");
  const double* tau_data = vector_data(tau, n, "tau");
  core.dynamics.set_force(f_ext ? vector_data(*f_ext, 2, "f_ext") : nullptr);
  const bool ok = core.dynamics.forward(q_data, dq_data, tau_data, out.mutable_data());
  core.dynamics.set_force(nullptr);
  if (!ok) throw std::domain_error("M(q) is not positive definite");
  return out;
}

py::tuple forward_derivatives(Core& core, const Array& q, const Array& dq, const Array& tau) {
  const auto n = core.dynamics.n();
  py::array_t<double> ddq(n);
  Matrix d_q(n, n), d_dq(n, n), d_tau(n, n);
  if (!core.derivatives.compute(core.dynamics, vector_data(q, n, "q"), vector_data(dq, n, "dq"),
                                vector_data(tau, n, "tau"), ddq.mutable_data(), d_q, d_dq,
                                d_tau))
    throw std::domain_error("M(q) is not positive definite");
  return py::make_tuple(ddq, d_q, d_dq, d_tau);
}

// f(x_k, u_k), ∂f/∂x and ∂f/∂u of the ideal-torque plant ẋ = (q̇, q̈) at N nodes at once
// (NonlinearMPC's shooting nodes): one call instead of N forward_derivatives.
py::tuple node_jacobians(Core& core, const Array& X, const Array& U) {
  const auto n = core.dynamics.n();
  const py::ssize_t nx = 2 * n;
  if (X.ndim() != 2 || X.shape(1) != nx)
    throw std::invalid_argument("X must have shape (N, " + std::to_string(nx) + ")");
  const py::ssize_t N = X.shape(0);
  if (U.ndim() != 2 || U.shape(0) != N || U.shape(1) != n)
    throw std::invalid_argument("U must have shape (" + std::to_string(N) + ", " +
                                std::to_string(n) + ")");
  py::array_t<double> f({N, nx});
  py::array_t<double> A({N, nx, nx});
  py::array_t<double> B({N, nx, static_cast<py::ssize_t>(n)});
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  bool ok = true;
  {
    py::gil_scoped_release release;
    Matrix d_q(n, n), d_dq(n, n), d_tau(n, n);
    const double* x_data = X.data();
    const double* u_data = U.data();
    double* f_data = f.mutable_data();
    double* a_data = A.mutable_data();
    double* b_data = B.mutable_data();
    std::fill_n(a_data, N * nx * nx, 0.0);
    std::fill_n(b_data, N * nx * n, 0.0);
    for (py::ssize_t k = 0; k < N && ok; ++k) {
      const double* x = x_data + k * nx;
      double* fk = f_data + k * nx;
      std::copy_n(x + n, n, fk);
      ok = core.derivatives.compute(core.dynamics, x, x + n, u_data + k * n, fk + n, d_q, d_dq,
                                    d_tau);
      Eigen::Map<RowMajor> a(a_data + k * nx * nx, nx, nx);
      Eigen::Map<RowMajor> b(b_data + k * nx * n, nx, n);
      a.block(0, n, n, n).setIdentity();
      a.block(n, 0, n, n) = d_q;
      a.block(n, n, n, n) = d_dq;
      b.block(n, 0, n, n) = d_tau;
    }
  }
  if (!ok) throw std::domain_error("M(q) is not positive definite");
  return py::make_tuple(f, A, B);
}

// x copied into a new array of the driven plant's state size, and u checked.
std::pair<py::array_t<double>, const double*> period_arguments(Core& core, const Array& x,
                                                               const Array& u,
                                                               ActuatorModel* actuator,
                                                               const Viscoelastic* branches) {
  core.plant.drive(actuator, branches);
  const auto d = core.plant.state_size();
  py::array_t<double> out(d);
  std::copy_n(vector_data(x, d, "x"), d, out.mutable_data());
  return {out, vector_data(u, core.plant.input_size(), "u")};
}

py::tuple advance_dp5(Core& core, const Array& x, const Array& u, double h, int substeps,
                      double q_bound, double dq_bound, const std::optional<Array>& forces,
                      ActuatorModel* actuator, const Viscoelastic* viscoelastic) {
  auto [out, u_data] = period_arguments(core, x, u, actuator, viscoelastic);
  const double* force_data = nullptr;
  if (forces) {
    if (forces->ndim() != 2 || forces->shape(0) != 6 * substeps || forces->shape(1) != 2)
      throw std::invalid_argument("forces must have shape (" + std::to_string(6 * substeps) +
                                  ", 2)");
    force_data = forces->data();
  }
  double* state = out.mutable_data();
  std::pair<int, int> result;
  {
    py::gil_scoped_release release;
    result = core.dp5.advance(core.plant, state, u_data, h, substeps, q_bound, dq_bound,
                              force_data);
  }
  return py::make_tuple(out, result.first, result.second);
}

py::tuple advance_exprb43(Core& core, const Array& x, const Array& u, double dt, int substeps,
                          double tolerance, int max_substeps, double q_bound, double dq_bound,
                          ActuatorModel* actuator, const Viscoelastic* viscoelastic) {
  auto [out, u_data] = period_arguments(core, x, u, actuator, viscoelastic);
  double* state = out.mutable_data();
  std::tuple<int, int, int> result;
  {
    py::gil_scoped_release release;
    result = core.exprb43.advance(core.plant, state, u_data, dt, substeps, tolerance,
                                  max_substeps, q_bound, dq_bound);
  }
  const auto n = core.dynamics.n();
  py::array_t<double> stage_q(n);
  Eigen::Map<Vector>(stage_q.mutable_data(), n) = core.exprb43.stage_q();
  return py::make_tuple(out, std::get<0>(result), std::get<1>(result), std::get<2>(result),
                        stage_q);
}

// The rollout of _core/sensitivity.hpp: x0 (nx,), s0 (nx, P), u (N, n_u), du (N, n_u, P);
// fields: (core⁺, actuator⁺ or None, column, step) per parameter of the model as a perturbed
// plant; linear: (column, ∂K/∂p, ∂D/∂p) per stiffness or damping parameter. Returns (status,
// period, X (N + 1, nx), S (N + 1, nx, P)).
py::tuple rollout_sensitivities(Core& core, const Array& x0, const Array& s0, const Array& u,
                                const Array& du, double dt, int substeps, double q_bound,
                                double dq_bound, ActuatorModel* actuator,
                                const std::vector<py::tuple>& fields,
                                const std::vector<py::tuple>& linear) {
  core.plant.drive(actuator, nullptr);
  if (core.dynamics.layout().rigid() != 0)
    throw std::invalid_argument("rollout sensitivities take an arm without rigid joints");
  const py::ssize_t nx = core.plant.state_size(), nu = core.plant.input_size();
  const int n = core.dynamics.n();
  if (u.ndim() != 2 || u.shape(1) != nu)
    throw std::invalid_argument("u must have shape (periods, " + std::to_string(nu) + ")");
  const py::ssize_t periods = u.shape(0);
  if (s0.ndim() != 2 || s0.shape(0) != nx)
    throw std::invalid_argument("s0 must have shape (" + std::to_string(nx) + ", P)");
  const py::ssize_t p = s0.shape(1);
  if (du.ndim() != 3 || du.shape(0) != periods || du.shape(1) != nu || du.shape(2) != p)
    throw std::invalid_argument("du must have shape (periods, n_u, P) = (" +
                                std::to_string(periods) + ", " + std::to_string(nu) + ", " +
                                std::to_string(p) + ")");
  if (!(dt > 0.0) || substeps < 1)
    throw std::invalid_argument("dt must be > 0 and substeps >= 1");
  const auto column_of = [p](const py::handle& h) {
    const int column = h.cast<int>();
    if (column < 0 || column >= p) throw std::invalid_argument("a field's column is not in S");
    return column;
  };
  std::vector<softmpc::core::FieldDifference> differences;
  for (const py::tuple& field : fields) {
    if (field.size() != 4) throw std::invalid_argument("a field is a 4-tuple");
    Core* plus = field[0].cast<Core*>();
    plus->plant.drive(field[1].is_none() ? nullptr : field[1].cast<ActuatorModel*>(), nullptr);
    if (plus->plant.state_size() != nx)
      throw std::invalid_argument("a perturbed plant's state size differs from the plant's");
    differences.push_back({&plus->plant, column_of(field[2]), field[3].cast<double>()});
  }
  std::vector<softmpc::core::LinearField> linear_fields;
  for (const py::tuple& field : linear) {
    if (field.size() != 3) throw std::invalid_argument("a linear field is a 3-tuple");
    linear_fields.push_back({column_of(field[0]), field[1].cast<Vector>(), field[2].cast<Vector>()});
    if (linear_fields.back().stiffness.size() != n || linear_fields.back().damping.size() != n)
      throw std::invalid_argument("a linear field's dK and dD must have n entries");
  }
  py::array_t<double> x_out({periods + 1, nx});
  py::array_t<double> s_out({periods + 1, nx, p});
  std::pair<int, int> result;
  {
    py::gil_scoped_release release;
    softmpc::core::Sensitivity sensitivity;
    result = sensitivity.rollout(
        core.plant, core.derivatives, actuator, vector_data(x0, nx, "x0"), s0.data(), u.data(),
        du.data(), static_cast<int>(periods), static_cast<int>(p), dt, substeps, differences,
        linear_fields, q_bound, dq_bound, x_out.mutable_data(), s_out.mutable_data());
  }
  return py::make_tuple(result.first, result.second, x_out, s_out);
}

using WritableArray = py::array_t<double, py::array::c_style>;

// B plants of one layout and actuator kind, one Core each (their parameters, Pinocchio data
// and work space), advanced over one control period with the rows of u held, split across
// `threads` threads with the GIL released: period(core, state, command) advances one plant's
// row in place and returns (status, failing substep or -1). x (B, d) is advanced in place;
// the rows of inactive plants are left alone. Returns (status, substep) per plant (a diverged
// plant's row holds the state of its failure).
template <typename Period>
py::tuple advance_batch(const std::vector<Core*>& cores, WritableArray x, const Array& u,
                        const py::list& actuators, const py::list& viscoelastic,
                        const py::array_t<bool, py::array::c_style | py::array::forcecast>& active,
                        int threads, const Period& period) {
  const auto count = static_cast<py::ssize_t>(cores.size());
  if (count < 1) throw std::invalid_argument("the batch needs at least one plant");
  if (static_cast<py::ssize_t>(actuators.size()) != count ||
      static_cast<py::ssize_t>(viscoelastic.size()) != count)
    throw std::invalid_argument("actuators and viscoelastic must have one entry per plant (" +
                                std::to_string(count) + ")");
  if (std::set<const Core*>(cores.begin(), cores.end()).size() != cores.size())
    throw std::invalid_argument("each plant of a batch needs a core of its own");
  py::ssize_t d = -1, m = -1;
  for (py::ssize_t i = 0; i < count; ++i) {
    const py::handle a = actuators[i], b = viscoelastic[i];
    cores[i]->plant.drive(a.is_none() ? nullptr : a.cast<ActuatorModel*>(),
                          b.is_none() ? nullptr : b.cast<const Viscoelastic*>());
    if (i == 0) {
      d = cores[0]->plant.state_size();
      m = cores[0]->plant.input_size();
    } else if (cores[i]->plant.state_size() != d || cores[i]->plant.input_size() != m) {
      throw std::invalid_argument("plant " + std::to_string(i) +
                                  " has another state or command size than plant 0");
    }
  }
  if (x.ndim() != 2 || x.shape(0) != count || x.shape(1) != d)
    throw std::invalid_argument("x must have shape (" + std::to_string(count) + ", " +
                                std::to_string(d) + ")");
  if (u.ndim() != 2 || u.shape(0) != count || u.shape(1) != m)
    throw std::invalid_argument("u must have shape (" + std::to_string(count) + ", " +
                                std::to_string(m) + ")");
  if (active.ndim() != 1 || active.shape(0) != count)
    throw std::invalid_argument("active must have shape (" + std::to_string(count) + ",)");
  py::array_t<int> status(count), failed(count);
  double* states = x.mutable_data();
  const double* commands = u.data();
  const bool* on = active.data();
  int* status_data = status.mutable_data();
  int* failed_data = failed.mutable_data();
  {
    py::gil_scoped_release release;
    softmpc::core::parallel_for(static_cast<int>(count), threads, [&](int i) {
      if (!on[i]) {
        status_data[i] = softmpc::core::kOk;
        failed_data[i] = -1;
        return;
      }
      const std::pair<int, int> result = period(*cores[i], states + i * d, commands + i * m);
      status_data[i] = result.first;
      failed_data[i] = result.second;
    });
  }
  return py::make_tuple(status, failed);
}

// advance_batch with `substeps` fixed DP5 steps of size h a period (advance_dp5's).
py::tuple advance_dp5_batch(const std::vector<Core*>& cores, WritableArray x, const Array& u,
                            double h, int substeps, double q_bound, double dq_bound,
                            const py::list& actuators, const py::list& viscoelastic,
                            const py::array_t<bool, py::array::c_style | py::array::forcecast>&
                                active,
                            int threads) {
  return advance_batch(cores, x, u, actuators, viscoelastic, active, threads,
                       [&](Core& core, double* state, const double* command) {
                         return core.dp5.advance(core.plant, state, command, h, substeps,
                                                 q_bound, dq_bound);
                       });
}

// advance_batch with `substeps` fixed exprb43 steps over the period dt, without error
// control (advance_exprb43 with an infinite tolerance and max_substeps = substeps, as
// Exprb43.advance_fixed calls it).
py::tuple advance_exprb43_batch(const std::vector<Core*>& cores, WritableArray x,
                                const Array& u, double dt, int substeps, double q_bound,
                                double dq_bound, const py::list& actuators,
                                const py::list& viscoelastic,
                                const py::array_t<bool, py::array::c_style |
                                                            py::array::forcecast>& active,
                                int threads) {
  if (substeps < 1)
    throw std::invalid_argument("substeps must be at least 1, got " + std::to_string(substeps));
  const double tolerance = std::numeric_limits<double>::infinity();
  return advance_batch(cores, x, u, actuators, viscoelastic, active, threads,
                       [&](Core& core, double* state, const double* command) {
                         const auto result =
                             core.exprb43.advance(core.plant, state, command, dt, substeps,
                                                  tolerance, substeps, q_bound, dq_bound);
                         return std::make_pair(std::get<0>(result), std::get<2>(result));
                       });
}

void bind_core(py::module_& module) {
  py::class_<Core>(module, "DynamicsCore")
      .def(py::init<const std::vector<softmpc::core::JointSpec>&, const Eigen::Vector3d&, int,
                    const std::vector<int>&, const Vector&, const Vector&, const Vector&,
                    std::vector<double>, std::vector<double>, std::vector<double>, double>(),
           py::arg("joints"), py::arg("gravity"), py::arg("rigid_joints"), py::arg("kinds"),
           py::arg("lengths"), py::arg("stiffness"), py::arg("damping"), py::arg("s_series"),
           py::arg("ds_series"), py::arg("d2s_series"), py::arg("series_threshold"))
      .def_property_readonly("n", [](const Core& core) { return core.dynamics.n(); })
      .def_property_readonly("rigid_joints",
                             [](const Core& core) { return core.dynamics.layout().rigid(); })
      .def("mass_matrix_and_bias", &mass_matrix_and_bias, py::arg("q"), py::arg("dq"),
           "(M(q), h(q, q̇)) for float vectors of shape (n,).")
      .def("forward", &forward, py::arg("q"), py::arg("dq"), py::arg("tau"),
           py::arg("f_ext") = py::none(),
           "q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h); ValueError if M is not positive definite.")
      .def("forward_derivatives", &forward_derivatives, py::arg("q"), py::arg("dq"),
           py::arg("tau"), "(q̈, ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ); ValueError if M is not positive definite.")
      .def("node_jacobians", &node_jacobians, py::arg("X"), py::arg("U"),
           "(f, ∂f/∂x, ∂f/∂u) of the ideal-torque plant ẋ = (q̇, q̈) at the rows of X (N, 2n) "
           "and U (N, n), shapes (N, 2n), (N, 2n, 2n), (N, 2n, n); ValueError if M is not "
           "positive definite at a node.")
      .def("advance_dp5", &advance_dp5, py::arg("x"), py::arg("u"), py::arg("h"),
           py::arg("substeps"), py::arg("q_bound"), py::arg("dq_bound"),
           py::arg("forces") = py::none(), py::arg("actuator") = py::none(),
           py::arg("viscoelastic") = py::none(),
           "(x, status, substep): `substeps` DP5 steps of size h with the command u held and "
           "optionally a tip force per stage, shape (6 substeps, 2) [N]; x = (q, q̇, z, w) and "
           "u are the actuator's (None: the ideal torque, x = (q, q̇), u = τ) and the "
           "viscoelastic branches' (None: elastic segments, no w; see _core/plant.hpp).")
      .def("rollout_sensitivities", &rollout_sensitivities, py::arg("x0"), py::arg("s0"),
           py::arg("u"), py::arg("du"), py::arg("dt"), py::arg("substeps"), py::arg("q_bound"),
           py::arg("dq_bound"), py::arg("actuator") = py::none(),
           py::arg("fields") = std::vector<py::tuple>(),
           py::arg("linear") = std::vector<py::tuple>(),
           "(status, period, X, S): the implicit-midpoint rollout of u (periods, n_u) from x0 and "
           "its sensitivities S = ∂x/∂p from s0 (nx, P), the input's du (periods, n_u, P), "
           "the perturbed plants in fields and the stiffness and damping fields in linear (see "
           "_core/sensitivity.hpp); status NOT_CONVERGED if Newton's method failed.")
      .def("advance_exprb43", &advance_exprb43, py::arg("x"), py::arg("u"), py::arg("dt"),
           py::arg("substeps"), py::arg("tolerance"), py::arg("max_substeps"),
           py::arg("q_bound"), py::arg("dq_bound"), py::arg("actuator") = py::none(),
           py::arg("viscoelastic") = py::none(),
           "(x, status, substeps, substep, stage_q): one control period dt of exprb43 with the "
           "command u held and error-controlled substeps over the whole state x = (q, q̇, z, w) "
           "(actuator None: the ideal torque; viscoelastic None: no w); substep is the failing one (-1 if OK), stage_q "
           "the q at which M(q) failed (NOT_POSITIVE_DEFINITE only; see _core/exprb43.hpp).");
}

// The EKF's update bound to the core whose dynamics it evaluates (IdealTorqueEkf in Python).
struct Ekf {
  Ekf(Core& core, softmpc::core::IdealTorqueEkf ekf) : core(core), ekf(std::move(ekf)) {}
  Core& core;
  softmpc::core::IdealTorqueEkf ekf;
};

void bind_ekf(py::module_& module) {
  py::class_<Ekf>(module, "IdealTorqueEkf")
      .def(py::init([](Core& core, double dt, const Vector& scale, const Vector& half_qc,
                       const Matrix& measurement, const Matrix& stiffness, const Matrix& damping,
                       const Matrix& offset, const Vector& initial, const Vector& lower,
                       const Vector& upper) {
             const int n = core.dynamics.n();
             return std::make_unique<Ekf>(
                 core, softmpc::core::IdealTorqueEkf(n, dt, scale, half_qc, measurement,
                                                     stiffness, damping, offset, initial,
                                                     lower, upper));
           }),
           py::keep_alive<1, 2>(), py::arg("core"), py::arg("dt"), py::arg("scale"),
           py::arg("half_qc"), py::arg("measurement"), py::arg("stiffness"),
           py::arg("damping"), py::arg("offset"), py::arg("initial"), py::arg("lower"),
           py::arg("upper"))
      .def(
          "update",
          [](Ekf& e, WritableArray s, WritableArray P, const Array& y, const Array& u) {
            const py::ssize_t size = e.ekf.size(), n = e.ekf.n();
            if (s.ndim() != 1 || s.shape(0) != size || P.ndim() != 2 || P.shape(0) != size ||
                P.shape(1) != size)
              throw std::invalid_argument("s and P must have shapes (" + std::to_string(size) +
                                          ",) and (" + std::to_string(size) + ", " +
                                          std::to_string(size) + ")");
            return e.ekf.update(e.core.dynamics, e.core.derivatives, s.mutable_data(),
                                P.mutable_data(), vector_data(y, n, "y"),
                                vector_data(u, n, "u"));
          },
          py::arg("s").noconvert(), py::arg("P").noconvert(), py::arg("y"), py::arg("u"),
          "status: one EKF update of s and P in place (float64, C order) with the sample y "
          "after the command u (see _core/ekf.hpp); s and P are unchanged unless OK (0).")
      .def(
          "set_values", [](Ekf& e, const Vector& values) { e.ekf.set_values(values); },
          py::arg("values"), "take the adapted values v the next update starts from")
      .def_property_readonly(
          "values", [](const Ekf& e) { return Vector(e.ekf.values()); },
          "the adapted values v after the last successful update")
      .def_property_readonly(
          "state", [](const Ekf& e) { return Vector(e.ekf.state()); },
          "the scaled state s the last update computed");
}

void bind_actuator(py::module_& module) {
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
  py::class_<Viscoelastic>(module, "Viscoelastic")
      .def(py::init<std::vector<int>, Vector, Vector>(), py::arg("coordinates"),
           py::arg("stiffness"), py::arg("time_constant"))
      .def_property_readonly("n_states", &Viscoelastic::n_states)
      .def(
          "torque",
          [](const Viscoelastic& branches, const Array& q, const Array& w) {
            const auto n = static_cast<py::ssize_t>(q.size());
            if (branches.max_coordinate() >= n)
              throw std::invalid_argument("q must cover coordinate " +
                                          std::to_string(branches.max_coordinate()));
            py::array_t<double> out(n);
            std::fill_n(out.mutable_data(), n, 0.0);
            branches.add_torque(q.data(), vector_data(w, branches.n_states(), "w"),
                                out.mutable_data());
            return out;
          },
          py::arg("q"), py::arg("w"), "the branches' torque on q [N·m] (eq. (V1)), shape (n,).")
      .def(
          "state_derivative",
          [](const Viscoelastic& branches, const Array& q, const Array& w) {
            if (branches.max_coordinate() >= q.size())
              throw std::invalid_argument("q must cover coordinate " +
                                          std::to_string(branches.max_coordinate()));
            py::array_t<double> out(branches.n_states());
            branches.state_derivative(q.data(), vector_data(w, branches.n_states(), "w"),
                                      out.mutable_data());
            return out;
          },
          py::arg("q"), py::arg("w"), "ẇ (eq. (V2)), shape (n_states,).");
}

// The control laws (_core/controllers.hpp) bound to the core whose dynamics they evaluate
// (AnalyticMpcLaw, PidLaw, ComputedTorqueLaw in Python; softmpc/controllers/compiled.py is
// their adapter).
softmpc::core::Limits limits_of(bool limited, const Vector& low, const Vector& high) {
  return softmpc::core::Limits{low, high, limited};
}

void bind_laws(py::module_& module) {
  using softmpc::core::ControlLaw;
  py::class_<ControlLaw>(module, "ControlLaw")
      .def_property_readonly("n", &ControlLaw::n)
      .def_property_readonly("reference_width", &ControlLaw::reference_width)
      .def(
          "step",
          [](ControlLaw& law, const Array& q, const Array& dq, const Array& reference) {
            const auto n = static_cast<py::ssize_t>(law.n());
            const double* q_data = vector_data(q, n, "q");
            const double* dq_data = vector_data(dq, n, "dq");
            if (reference.size() != law.reference_width())
              throw std::invalid_argument("reference must have " +
                                          std::to_string(law.reference_width()) + " values");
            py::array_t<double> tau(n);
            double objective = 0.0;
            const int status =
                law.step(q_data, dq_data, reference.data(), tau.mutable_data(), &objective);
            return py::make_tuple(status, tau, objective);
          },
          py::arg("q"), py::arg("dq"), py::arg("reference"),
          "(status, τ, objective): one step at (q, q̇) with the law's reference row "
          "(reference_width values); the law's state is unchanged unless status is 0.")
      .def("reset", &ControlLaw::reset, "clear the law's state (integrals) before a new run");
  py::class_<softmpc::core::AnalyticMpcLaw, ControlLaw>(module, "AnalyticMpcLaw")
      .def(py::init([](Core& core, const Vector& step_times, const Matrix& tracking_hessian,
                       const Matrix& tracking_gain, const Matrix& input_hessian,
                       const Matrix& input_bias, const Matrix& psi_q_acc, const Matrix& psi_q,
                       const Matrix& psi_tau) {
             return std::make_unique<softmpc::core::AnalyticMpcLaw>(
                 core.dynamics, step_times, tracking_hessian, tracking_gain, input_hessian,
                 input_bias, psi_q_acc, psi_q, psi_tau);
           }),
           py::keep_alive<1, 2>(), py::arg("core"), py::arg("step_times"),
           py::arg("tracking_hessian"), py::arg("tracking_gain"), py::arg("input_hessian"),
           py::arg("input_bias"), py::arg("psi_q_acc"), py::arg("psi_q"), py::arg("psi_tau"));
  py::class_<softmpc::core::PidLaw, ControlLaw>(module, "PidLaw")
      .def(py::init([](const Vector& kp, const Vector& ki, const Vector& kd, double dt,
                       bool limited, const Vector& low, const Vector& high) {
             return std::make_unique<softmpc::core::PidLaw>(kp, ki, kd, dt,
                                                            limits_of(limited, low, high));
           }),
           py::arg("kp"), py::arg("ki"), py::arg("kd"), py::arg("dt"), py::arg("limited"),
           py::arg("low"), py::arg("high"))
      .def_property_readonly("started", &softmpc::core::PidLaw::started)
      .def_property_readonly(
          "integral", [](const softmpc::core::PidLaw& law) { return Vector(law.integral()); })
      .def_property_readonly(
          "previous_error",
          [](const softmpc::core::PidLaw& law) { return Vector(law.previous_error()); })
      .def("set_state", &softmpc::core::PidLaw::set_state, py::arg("integral"),
           py::arg("previous_error"));
  py::class_<softmpc::core::ComputedTorqueLaw, ControlLaw>(module, "ComputedTorqueLaw")
      .def(py::init([](Core& core, const Vector& kp, const Vector& kd, const Vector& ki,
                       double dt, bool limited, const Vector& low, const Vector& high) {
             return std::make_unique<softmpc::core::ComputedTorqueLaw>(
                 core.dynamics, kp, kd, ki, dt, limits_of(limited, low, high));
           }),
           py::keep_alive<1, 2>(), py::arg("core"), py::arg("kp"), py::arg("kd"), py::arg("ki"),
           py::arg("dt"), py::arg("limited"), py::arg("low"), py::arg("high"))
      .def_property_readonly("integral",
                             [](const softmpc::core::ComputedTorqueLaw& law) {
                               return Vector(law.integral());
                             })
      .def("set_integral", &softmpc::core::ComputedTorqueLaw::set_integral, py::arg("integral"));
}

void check_rows(const WritableArray& a, py::ssize_t rows, py::ssize_t cols, const char* name) {
  const bool ok = cols < 0 ? (a.ndim() == 1 && a.shape(0) == rows)
                           : (a.ndim() == 2 && a.shape(0) == rows && a.shape(1) == cols);
  if (!ok)
    throw std::invalid_argument(std::string(name) + " must have " + std::to_string(rows) +
                                " rows of " + std::to_string(std::max<py::ssize_t>(cols, 1)) +
                                " values (float64, C order)");
}

// simulate's compiled loop (_core/closed_loop.hpp) over periods [k0, k1).
py::tuple run_closed_loop(Core& core, softmpc::core::ControlLaw& law, WritableArray x, int k0,
                          int k1, const Array& references, WritableArray q, WritableArray dq,
                          WritableArray z, WritableArray u, WritableArray controller_time,
                          std::optional<WritableArray> objective, int every, bool exprb43,
                          double dt, int coarse_substeps, int substeps, double tolerance,
                          int max_substeps, double q_bound, double dq_bound,
                          const Viscoelastic* viscoelastic) {
  core.plant.drive(nullptr, viscoelastic);
  const py::ssize_t n = core.dynamics.n(), d = core.plant.state_size();
  if (law.n() != n) throw std::invalid_argument("the law and the plant differ in n");
  if (x.ndim() != 1 || x.shape(0) != d)
    throw std::invalid_argument("x must have shape (" + std::to_string(d) + ",)");
  if (every < 1 || k0 < 0 || k1 < k0 || references.ndim() != 2 || references.shape(0) < k1 ||
      references.shape(1) != law.reference_width())
    throw std::invalid_argument("references must have a row of " +
                                std::to_string(law.reference_width()) + " values per period");
  const py::ssize_t samples = q.ndim() == 2 ? q.shape(0) : 0;
  if (samples < (k1 - 1) / every + 1)
    throw std::invalid_argument("q must have a row per recorded period");
  check_rows(q, samples, n, "q");
  check_rows(dq, samples, n, "dq");
  check_rows(z, samples, d - 2 * n, "z");
  check_rows(u, samples, n, "u");
  if (controller_time.ndim() != 1 || controller_time.shape(0) < (k1 - 1) / every + 1)
    throw std::invalid_argument("controller_time must have an entry per recorded period");
  if (objective) check_rows(*objective, samples, -1, "objective");
  softmpc::core::PeriodSettings settings{exprb43, dt, coarse_substeps, tolerance,
                                         max_substeps, q_bound, dq_bound};
  softmpc::core::LoopRecords records{q.mutable_data(),
                                     dq.mutable_data(),
                                     z.mutable_data(),
                                     u.mutable_data(),
                                     controller_time.mutable_data(),
                                     objective ? objective->mutable_data() : nullptr,
                                     every};
  py::array_t<double> applied(n);
  std::fill_n(applied.mutable_data(), n, 0.0);
  std::tuple<int, int, int> result;
  {
    py::gil_scoped_release release;
    result = core.loop.run(core.plant, law, settings, x.mutable_data(), k0, k1,
                           references.data(), records, substeps, applied.mutable_data());
  }
  return py::make_tuple(std::get<0>(result), std::get<1>(result), std::get<2>(result),
                        substeps, applied, Vector(core.loop.last_state()),
                        core.loop.last_objective());
}

}  // namespace

PYBIND11_MODULE(_dynamics_core, module) {
  module.doc() =
      "The compiled core of softmpc's dynamics (see softmpc/model/_dynamics_core.cpp); used "
      "through softmpc.model.backends.compiled, not directly.";
  module.attr("OK") = softmpc::core::kOk;
  module.attr("OUT_OF_RANGE") = softmpc::core::kOutOfRange;
  module.attr("NOT_POSITIVE_DEFINITE") = softmpc::core::kNotPositiveDefinite;
  module.attr("ABOVE_TOLERANCE") = softmpc::core::kAboveTolerance;
  module.attr("NOT_CONVERGED") = softmpc::core::kNotConverged;
  module.def(
      "phi_functions",
      [](const Matrix& A, double h, bool augmented) {
        if (A.rows() != A.cols() || A.rows() == 0)
          throw std::invalid_argument("A must be a non-empty square matrix");
        softmpc::core::PhiFunctions phi;
        phi.compute(A, h, augmented);
        return py::make_tuple(phi.half_phi1, phi.phi1, phi.phi3, phi.phi4, phi.augmented);
      },
      py::arg("A"), py::arg("h"), py::arg("augmented") = false,
      "(φ1(hA/2), φ1(hA), φ3(hA), φ4(hA), augmented): exprb43's φ matrices as advance_exprb43 "
      "computes them; augmented=True forces the augmented-exponential route (for tests).");
  module.def(
      "condense",
      [](const Array& Fx, const Array& Fu, const Array& gaps, const Array& c0) {
        if (Fx.ndim() != 3 || Fx.shape(1) != Fx.shape(2))
          throw std::invalid_argument("Fx must have shape (N, nx, nx)");
        const py::ssize_t N = Fx.shape(0), nx = Fx.shape(1);
        if (Fu.ndim() != 3 || Fu.shape(0) != N || Fu.shape(1) != nx)
          throw std::invalid_argument("Fu must have shape (N, nx, nu) with Fx's N and nx");
        const py::ssize_t nu = Fu.shape(2);
        if (gaps.ndim() != 2 || gaps.shape(0) != N || gaps.shape(1) != nx)
          throw std::invalid_argument("gaps must have shape (N, nx)");
        py::array_t<double> M({N + 1, nx, 1 + N * nu});
        std::fill_n(M.mutable_data(), M.size(), 0.0);
        const double* c0_data = vector_data(c0, nx, "c0");
        {
          py::gil_scoped_release release;
          softmpc::core::condense(static_cast<int>(N), static_cast<int>(nx),
                                  static_cast<int>(nu), Fx.data(), Fu.data(), gaps.data(),
                                  c0_data, M.mutable_data());
        }
        return M;
      },
      py::arg("Fx"), py::arg("Fu"), py::arg("gaps"), py::arg("c0"),
      "M, shape (N + 1, nx, 1 + N nu): M_0 = [c0 | 0], M_{k+1} = Fx_k M_k + [gap_k | Fu_k in "
      "block k] (NonlinearMPC's condensing, see _core/condensing.hpp).");
  module.def("advance_dp5_batch", &advance_dp5_batch, py::arg("cores"), py::arg("x").noconvert(),
             py::arg("u"), py::arg("h"), py::arg("substeps"), py::arg("q_bound"),
             py::arg("dq_bound"), py::arg("actuators"), py::arg("viscoelastic"),
             py::arg("active"), py::arg("threads") = 0,
             "(status, substep), each (B,): one control period of `substeps` DP5 steps of "
             "size h for each of the B plants (one DynamicsCore each, with its actuator and "
             "viscoelastic branches or None) with the rows of u held, the rows of x (B, d; "
             "float64, C order) advanced in place, the plants with active False skipped, "
             "across `threads` threads (0: the hardware's) with the GIL released (see "
             "_core/batch.hpp).");
  module.def("advance_exprb43_batch", &advance_exprb43_batch, py::arg("cores"),
             py::arg("x").noconvert(), py::arg("u"), py::arg("dt"), py::arg("substeps"),
             py::arg("q_bound"), py::arg("dq_bound"), py::arg("actuators"),
             py::arg("viscoelastic"), py::arg("active"), py::arg("threads") = 0,
             "(status, substep), each (B,): advance_dp5_batch with one control period dt of "
             "`substeps` fixed exprb43 steps per plant, without error control (advance_exprb43 "
             "with tolerance inf and max_substeps = substeps).");
  module.attr("EKF_INPUT") = softmpc::core::kEkfInput;
  module.attr("EKF_MODEL") = softmpc::core::kEkfModel;
  module.attr("EKF_NOT_FINITE") = softmpc::core::kEkfNotFinite;
  module.attr("EKF_INNOVATION") = softmpc::core::kEkfInnovation;
  module.attr("EKF_DIVERGED") = softmpc::core::kEkfDiverged;
  bind_core(module);
  bind_actuator(module);
  bind_ekf(module);
  module.attr("LOOP_OK") = softmpc::core::kLoopOk;
  module.attr("LOOP_LAW") = softmpc::core::kLoopLaw;
  module.attr("LOOP_INTEGRATOR") = softmpc::core::kLoopIntegrator;
  bind_laws(module);
  module.def("run_closed_loop", &run_closed_loop, py::arg("core"), py::arg("law"),
             py::arg("x").noconvert(), py::arg("k0"), py::arg("k1"), py::arg("references"),
             py::arg("q").noconvert(), py::arg("dq").noconvert(), py::arg("z").noconvert(),
             py::arg("u").noconvert(), py::arg("controller_time").noconvert(),
             py::arg("objective").noconvert(), py::arg("every"), py::arg("exprb43"),
             py::arg("dt"), py::arg("coarse_substeps"), py::arg("substeps"),
             py::arg("tolerance"), py::arg("max_substeps"), py::arg("q_bound"),
             py::arg("dq_bound"), py::arg("viscoelastic") = py::none(),
             "(status, detail, period, substeps, applied, last_x, last_objective): simulate's loop of `law` on "
             "`core`'s ideal-torque plant over periods [k0, k1) from x (in place), recording "
             "every `every`-th period into q, dq, z, u, controller_time, objective (None: "
             "no objective); see _core/closed_loop.hpp.");
}
