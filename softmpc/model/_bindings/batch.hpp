// A fragment of softmpc/model/_dynamics_core.cpp, included within its anonymous namespace
// after the pybind11, Eigen and _core/ headers: a batch of plants advanced over one period
// (PlantBatch in Python).
#pragma once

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
