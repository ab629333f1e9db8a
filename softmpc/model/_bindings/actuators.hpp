// A fragment of softmpc/model/_dynamics_core.cpp, included within its anonymous namespace
// after the pybind11, Eigen and _core/ headers: the actuators and the viscoelastic branches.
#pragma once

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
