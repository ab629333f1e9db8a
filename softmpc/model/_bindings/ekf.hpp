// A fragment of softmpc/model/_dynamics_core.cpp, included within its anonymous namespace
// after the pybind11, Eigen and _core/ headers: the EKF's update.
#pragma once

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
