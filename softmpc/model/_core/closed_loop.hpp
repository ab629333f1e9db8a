// The sampled-data loop of softmpc/sim/loop.py (simulate) for a loop that is compiled
// whole: a control law of _core/controllers.hpp stepped once per control period, its τ held
// over the period by the period integrator of the Python integrator (exprb43 with its
// error control and its substep count carried from period to period, exprb43.py's advance;
// or fixed DP5 substeps, dp5.py's), and every `every`-th period recorded into the arrays
// softmpc.sim.loop's recording holds. Only the ideal-torque input without a delay line (u =
// τ as issued): simulate takes this loop only then, and takes its own loop again, from the
// start, when a period here fails, so that every error is the one its loop raises.
// run_loops runs B such loops, each a LoopTask of its own plant, law and arrays, across
// threads (parallel_for of batch.hpp): simulate_batch's loops (softmpc/sim/batched_loop.py).
#pragma once

#include <algorithm>
#include <chrono>
#include <tuple>
#include <vector>

#include <Eigen/Core>

#include "batch.hpp"
#include "common.hpp"
#include "controllers.hpp"
#include "dp5.hpp"
#include "exprb43.hpp"
#include "plant.hpp"

namespace softmpc::core {

// What ClosedLoop::run returns in `status`.
constexpr int kLoopOk = 0;
constexpr int kLoopLaw = 1;         // the law's step failed (kLaw* in `detail`)
constexpr int kLoopIntegrator = 2;  // the period integrator failed (kOutOfRange, ... in detail)
constexpr int kLoopThrew = 3;       // the loop threw (e.g. out of memory); its arrays are partial

// The period integrator's settings (softmpc/sim/integrators/exprb43.py, dp5.py).
struct PeriodSettings {
  bool exprb43 = true;  // else DP5
  double dt = 1e-3;     // the control period [s]
  int coarse_substeps = 1;  // exprb43: the fewest substeps; DP5: its substeps
  double tolerance = 1e-8;
  int max_substeps = 4096;
  double q_bound = 0.0, dq_bound = 0.0;
};

// The records of every `every`-th period, row k / every (arrays of softmpc.sim.loop's
// _Recording, C order): q, q̇ (n), z (n_z), u (n_u = n), the law's time [s], its objective
// (null if it has none).
struct LoopRecords {
  double *q, *dq, *z, *u, *controller_time, *objective;
  int every;
};

class ClosedLoop {
 public:
  // Periods [k0, k1) from the state x (in place) with the law's reference row k at
  // references + k * law.reference_width(). `substeps`: exprb43's substep count of the last
  // period (updated), `applied` the τ held over the last period advanced. Returns (status,
  // detail, the failing period; -1 if OK); last_state() and last_objective() are then the
  // state at the start of the last period stepped and the law's objective there.
  std::tuple<int, int, int> run(Plant& plant, ControlLaw& law, const PeriodSettings& settings,
                                double* x, int k0, int k1, const double* references,
                                const LoopRecords& records, int& substeps, double* applied) {
    const int n = plant.n(), d = plant.state_size(), width = law.reference_width();
    const int n_z = d - 2 * n;
    tau_.resize(n);
    using Clock = std::chrono::steady_clock;
    for (int k = k0; k < k1; ++k) {
      double objective = 0.0;
      const auto start = Clock::now();
      const int law_status =
          law.step(x, x + n, references + static_cast<std::ptrdiff_t>(k) * width, tau_.data(),
                   &objective);
      const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
      if (law_status != kLawOk) return {kLoopLaw, law_status, k};
      last_state_ = Eigen::Map<const Vector>(x, d);
      last_objective_ = objective;
      if (k % records.every == 0) {
        const std::ptrdiff_t row = k / records.every;
        std::copy_n(x, n, records.q + row * n);
        std::copy_n(x + n, n, records.dq + row * n);
        std::copy_n(x + 2 * n, n_z, records.z + row * n_z);
        std::copy_n(tau_.data(), n, records.u + row * n);
        records.controller_time[row] = elapsed;
        if (records.objective != nullptr) records.objective[row] = objective;
      }
      int status;
      if (settings.exprb43) {
        const int start_with = std::max(settings.coarse_substeps, substeps / 2);
        int used;
        std::tie(status, used, std::ignore) =
            exprb43_.advance(plant, x, tau_.data(), settings.dt, start_with, settings.tolerance,
                             settings.max_substeps, settings.q_bound, settings.dq_bound);
        if (status == kOk) substeps = used;
      } else {
        status = dp5_.advance(plant, x, tau_.data(), settings.dt / settings.coarse_substeps,
                              settings.coarse_substeps, settings.q_bound, settings.dq_bound)
                     .first;
      }
      if (status != kOk) return {kLoopIntegrator, status, k};
      std::copy_n(tau_.data(), n, applied);
    }
    return {kLoopOk, kOk, -1};
  }

  const Vector& last_state() const { return last_state_; }
  double last_objective() const { return last_objective_; }

 private:
  Vector tau_, last_state_;
  double last_objective_ = 0.0;
  Exprb43 exprb43_;
  Dp5 dp5_;
};

// One closed loop's periods [k0, k1): ClosedLoop::run's arguments (the plant, law and arrays
// belong to this task alone) and, once run, its result (status, detail, failing period).
struct LoopTask {
  ClosedLoop* loop;
  Plant* plant;
  ControlLaw* law;
  PeriodSettings settings;
  double* x;
  int k0, k1;
  const double* references;
  LoopRecords records;
  int substeps;
  double* applied;
  std::tuple<int, int, int> result{kLoopOk, kOk, -1};
};

// Runs one task; an exception ends that task with kLoopThrew (detail 0, period k0) instead of
// leaving it, so that a batch's other tasks go on.
inline void run_task(LoopTask& task) {
  try {
    task.result = task.loop->run(*task.plant, *task.law, task.settings, task.x, task.k0,
                                 task.k1, task.references, task.records, task.substeps,
                                 task.applied);
  } catch (...) {
    task.result = {kLoopThrew, kOk, task.k0};
  }
}

// Runs every task once on `threads` threads (thread_count); each task's loop, plant and law
// must be its own (the tasks share nothing).
inline void run_loops(std::vector<LoopTask>& tasks, int threads) {
  parallel_for(static_cast<int>(tasks.size()), threads,
               [&](int i) { run_task(tasks[static_cast<std::size_t>(i)]); });
}

}  // namespace softmpc::core
