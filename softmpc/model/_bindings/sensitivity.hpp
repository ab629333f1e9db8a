// A fragment of softmpc/model/_dynamics_core.cpp, included within its anonymous namespace
// after the pybind11, Eigen and _core/ headers: the rollout sensitivities' call.
#pragma once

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
        core.plant, core.derivatives, vector_data(x0, nx, "x0"), s0.data(), u.data(),
        du.data(), static_cast<int>(periods), static_cast<int>(p), dt, substeps, differences,
        linear_fields, q_bound, dq_bound, x_out.mutable_data(), s_out.mutable_data());
  }
  return py::make_tuple(result.first, result.second, x_out, s_out);
}
