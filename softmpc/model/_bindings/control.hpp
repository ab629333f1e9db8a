// A fragment of softmpc/model/_dynamics_core.cpp, included within its anonymous namespace
// after the pybind11, Eigen and _core/ headers: the control laws and simulate's compiled loop.
#pragma once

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
