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

// One closed loop's arguments checked against its core and law (with the GIL held) as a task
// of _core/closed_loop.hpp over periods [k0, k1) writing into the arrays; `applied` (n values)
// receives the τ held over the last period advanced.
softmpc::core::LoopTask loop_task(Core& core, softmpc::core::ControlLaw& law, WritableArray& x,
                                  int k0, int k1, const Array& references, WritableArray& q,
                                  WritableArray& dq, WritableArray& z, WritableArray& u,
                                  WritableArray& controller_time,
                                  std::optional<WritableArray>& objective, int every, bool exprb43,
                                  double dt, int coarse_substeps, int substeps, double tolerance,
                                  int max_substeps, double q_bound, double dq_bound,
                                  const Viscoelastic* viscoelastic, double* applied) {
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
  std::fill_n(applied, n, 0.0);
  return softmpc::core::LoopTask{
      &core.loop,
      &core.plant,
      &law,
      softmpc::core::PeriodSettings{exprb43, dt, coarse_substeps, tolerance, max_substeps,
                                    q_bound, dq_bound},
      x.mutable_data(),
      k0,
      k1,
      references.data(),
      softmpc::core::LoopRecords{q.mutable_data(), dq.mutable_data(), z.mutable_data(),
                                 u.mutable_data(), controller_time.mutable_data(),
                                 objective ? objective->mutable_data() : nullptr, every},
      substeps,
      applied};
}

// What run_closed_loop returns for a task that has run.
py::tuple loop_outcome(const softmpc::core::LoopTask& task, const py::array_t<double>& applied) {
  return py::make_tuple(std::get<0>(task.result), std::get<1>(task.result),
                        std::get<2>(task.result), task.substeps, applied,
                        Vector(task.loop->last_state()), task.loop->last_objective());
}

// simulate's compiled loop (_core/closed_loop.hpp) over periods [k0, k1).
py::tuple run_closed_loop(Core& core, softmpc::core::ControlLaw& law, WritableArray x, int k0,
                          int k1, const Array& references, WritableArray q, WritableArray dq,
                          WritableArray z, WritableArray u, WritableArray controller_time,
                          std::optional<WritableArray> objective, int every, bool exprb43,
                          double dt, int coarse_substeps, int substeps, double tolerance,
                          int max_substeps, double q_bound, double dq_bound,
                          const Viscoelastic* viscoelastic) {
  py::array_t<double> applied(core.dynamics.n());
  softmpc::core::LoopTask task =
      loop_task(core, law, x, k0, k1, references, q, dq, z, u, controller_time, objective, every,
                exprb43, dt, coarse_substeps, substeps, tolerance, max_substeps, q_bound,
                dq_bound, viscoelastic, applied.mutable_data());
  {
    py::gil_scoped_release release;
    softmpc::core::run_task(task);
  }
  return loop_outcome(task, applied);
}

constexpr std::size_t kLoopArguments = 22;  // run_closed_loop's, core to viscoelastic

// B closed loops, each a tuple of run_closed_loop's 22 arguments (a core and a law of its
// own), run across `threads` threads with the GIL released; one run_closed_loop result per
// loop, a loop that fails (or throws: LOOP_THREW) leaving the others to finish.
py::list run_closed_loops(const py::list& loops, int threads) {
  std::vector<softmpc::core::LoopTask> tasks;
  std::vector<Array> references;  // a converted copy must live as long as its task
  std::vector<py::array_t<double>> applied;
  std::set<const void*> owners;
  tasks.reserve(loops.size());
  references.reserve(loops.size());
  applied.reserve(loops.size());
  for (std::size_t i = 0; i < loops.size(); ++i) {
    const std::string which = "loop " + std::to_string(i);
    const auto item = loops[i].cast<py::tuple>();
    if (item.size() != kLoopArguments)
      throw std::invalid_argument(which + " must be a tuple of run_closed_loop's 22 arguments, got " +
                                  std::to_string(item.size()));
    auto& core = item[0].cast<Core&>();
    auto& law = item[1].cast<softmpc::core::ControlLaw&>();
    if (!owners.insert(&core).second || !owners.insert(&law).second)
      throw std::invalid_argument(which + " shares its core or its law with an earlier loop");
    const auto array = [&](std::size_t j, const char* name) {
      if (!WritableArray::check_(item[j]))
        throw std::invalid_argument(which + ": " + name + " must be a float64 array in C order");
      return item[j].cast<WritableArray>();
    };
    WritableArray x = array(2, "x"), q = array(6, "q"), dq = array(7, "dq"), z = array(8, "z"),
                  u = array(9, "u"), controller_time = array(10, "controller_time");
    std::optional<WritableArray> objective;
    if (!item[11].is_none()) objective = array(11, "objective");
    references.push_back(item[5].cast<Array>());
    applied.emplace_back(core.dynamics.n());
    tasks.push_back(loop_task(
        core, law, x, item[3].cast<int>(), item[4].cast<int>(), references.back(), q, dq, z, u,
        controller_time, objective, item[12].cast<int>(), item[13].cast<bool>(),
        item[14].cast<double>(), item[15].cast<int>(), item[16].cast<int>(),
        item[17].cast<double>(), item[18].cast<int>(), item[19].cast<double>(),
        item[20].cast<double>(),
        item[21].is_none() ? nullptr : item[21].cast<const Viscoelastic*>(),
        applied.back().mutable_data()));
  }
  {
    py::gil_scoped_release release;
    softmpc::core::run_loops(tasks, threads);
  }
  py::list out;
  for (std::size_t i = 0; i < tasks.size(); ++i) out.append(loop_outcome(tasks[i], applied[i]));
  return out;
}

void bind_closed_loop(py::module_& module) {
  module.attr("LOOP_OK") = softmpc::core::kLoopOk;
  module.attr("LOOP_LAW") = softmpc::core::kLoopLaw;
  module.attr("LOOP_INTEGRATOR") = softmpc::core::kLoopIntegrator;
  module.attr("LOOP_THREW") = softmpc::core::kLoopThrew;
  module.def("run_closed_loop", &run_closed_loop, py::arg("core"), py::arg("law"),
             py::arg("x").noconvert(), py::arg("k0"), py::arg("k1"), py::arg("references"),
             py::arg("q").noconvert(), py::arg("dq").noconvert(), py::arg("z").noconvert(),
             py::arg("u").noconvert(), py::arg("controller_time").noconvert(),
             py::arg("objective").noconvert(), py::arg("every"), py::arg("exprb43"),
             py::arg("dt"), py::arg("coarse_substeps"), py::arg("substeps"),
             py::arg("tolerance"), py::arg("max_substeps"), py::arg("q_bound"),
             py::arg("dq_bound"), py::arg("viscoelastic") = py::none(),
             "(status, detail, period, substeps, applied, last_x, last_objective): simulate's "
             "loop of `law` on `core`'s ideal-torque plant over periods [k0, k1) from x (in "
             "place), recording every `every`-th period into q, dq, z, u, controller_time, "
             "objective (None: no objective); see _core/closed_loop.hpp.");
  module.def("run_closed_loops", &run_closed_loops, py::arg("loops"), py::arg("threads") = 0,
             "[run_closed_loop's result per loop]: B loops, each a tuple of run_closed_loop's "
             "22 arguments with a core and a law of its own, across `threads` threads (0: the "
             "hardware's) with the GIL released; a loop that fails leaves the others to "
             "finish (see _core/closed_loop.hpp's run_loops).");
}
