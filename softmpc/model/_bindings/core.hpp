// A fragment of softmpc/model/_dynamics_core.cpp, included within its anonymous namespace
// after the pybind11, Eigen and _core/ headers: the DynamicsCore that Python holds and its
// dynamics and period calls.
#pragma once

using softmpc::core::ActuatorModel;
using softmpc::core::Contacts;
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
       int rigid_joints, const std::vector<int>& kinds, const std::vector<int>& coordinates,
       const Vector& lengths, const Vector& stiffness, const Vector& damping,
       std::vector<double> s_series, std::vector<double> ds_series,
       std::vector<double> d2s_series, double series_threshold, double square_series_threshold)
      : dynamics(joints, gravity,
                 softmpc::core::CoordinateLayout(
                     rigid_joints, kinds, coordinates, lengths,
                     softmpc::core::HalfSinc(std::move(s_series), std::move(ds_series),
                                             std::move(d2s_series), series_threshold),
                     square_series_threshold),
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
  core.dynamics.set_force(f_ext ? vector_data(*f_ext, core.dynamics.layout().space(), "f_ext")
                                : nullptr);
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
                                                               const Viscoelastic* branches,
                                                               Contacts* contacts) {
  core.plant.drive(actuator, branches, contacts);
  const auto d = core.plant.state_size();
  py::array_t<double> out(d);
  std::copy_n(vector_data(x, d, "x"), d, out.mutable_data());
  return {out, vector_data(u, core.plant.input_size(), "u")};
}

py::tuple advance_dp5(Core& core, const Array& x, const Array& u, double h, int substeps,
                      double q_bound, double dq_bound, const std::optional<Array>& forces,
                      ActuatorModel* actuator, const Viscoelastic* viscoelastic,
                      Contacts* contacts) {
  auto [out, u_data] = period_arguments(core, x, u, actuator, viscoelastic, contacts);
  const double* force_data = nullptr;
  if (forces) {
    const int space = core.dynamics.layout().space();
    if (forces->ndim() != 2 || forces->shape(0) != 6 * substeps || forces->shape(1) != space)
      throw std::invalid_argument("forces must have shape (" + std::to_string(6 * substeps) +
                                  ", " + std::to_string(space) + ")");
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

// (f, A, B) of the plant driven by the actuator and branches at (x, u): Plant::jacobians,
// the analytical f = ẋ, ∂f/∂x and ∂f/∂u that exprb43 and the sensitivity rollout take.
py::tuple plant_jacobians(Core& core, const Array& x, const Array& u, ActuatorModel* actuator,
                          const Viscoelastic* viscoelastic) {
  auto [state, u_data] = period_arguments(core, x, u, actuator, viscoelastic, nullptr);
  const auto d = core.plant.state_size();
  const auto m = core.plant.input_size();
  Vector f(d);
  Matrix A(d, d), B(d, m);
  const bool ok = core.plant.jacobians(core.derivatives, Eigen::Map<const Vector>(state.data(), d),
                                       u_data, f, A, &B);
  if (!ok) throw std::domain_error("M(q) is not positive definite");
  py::array_t<double> f_out(d);
  Eigen::Map<Vector>(f_out.mutable_data(), d) = f;
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  py::array_t<double> a_out({static_cast<py::ssize_t>(d), static_cast<py::ssize_t>(d)});
  py::array_t<double> b_out({static_cast<py::ssize_t>(d), static_cast<py::ssize_t>(m)});
  Eigen::Map<RowMajor>(a_out.mutable_data(), d, d) = A;
  Eigen::Map<RowMajor>(b_out.mutable_data(), d, m) = B;
  return py::make_tuple(f_out, a_out, b_out);
}

py::tuple advance_exprb43(Core& core, const Array& x, const Array& u, double dt, int substeps,
                          double tolerance, int max_substeps, double q_bound, double dq_bound,
                          ActuatorModel* actuator, const Viscoelastic* viscoelastic,
                          Contacts* contacts) {
  auto [out, u_data] = period_arguments(core, x, u, actuator, viscoelastic, contacts);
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


using WritableArray = py::array_t<double, py::array::c_style>;
