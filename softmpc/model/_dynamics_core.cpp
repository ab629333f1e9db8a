// The compiled core of softmpc's dynamics, bound to Python (softmpc/model/backends/
// compiled.py is its one adapter): the dynamics of a model in its coordinates q (rigid
// joints, then each arm's segment coordinates) pulled back from Pinocchio's C++ crba and
// rnea, their analytical derivatives, the actuators and the two period integrators that the
// integrators of softmpc/sim/integrators/ use as their fast path. One concept per header:
//
//   _core/common.hpp       numeric types, status codes, the divergence check
//   _core/half_sinc.hpp    s(q) = sin(q/2)/q, its series and closed forms
//   _core/spatial_chain.hpp  jets, σ(θ²), a spatial segment's ξ and its derivatives
//   _core/layout.hpp       the coordinate layout and its mapping ξ = m(q), per segment kind
//   _core/rigid_model.hpp  the rigid robot rebuilt from the Python Pinocchio model
//   _core/dynamics.hpp     M(q), h(q, q̇), q̈ (eqs. (2)-(3)), the planar tip force
//   _core/derivatives.hpp  ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ (docs/derivatives.md)
//   _core/actuators.hpp    the pressure lag, the pressure source, the valve-fed chamber
//   _core/contact_geometry.hpp  signed distances, the arcs and their deepest points (G1)-(G3)
//   _core/contact.hpp      a planar arm's contacts with fixed primitives, Q (C1)-(C4)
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
// The bindings are this file (the module, DynamicsCore's methods) and its fragments in
// _bindings/, one per group of calls: core (DynamicsCore and its dynamics and period calls),
// contact (Contacts), sensitivity, batch, actuators, control (the laws and the compiled
// loop), ekf.
//
// The Python code is the reference of each (the NumPy backend, the actuator classes, the
// integrators' NumPy paths, the EKF of softmpc/estimators/ekf.py, the controllers of
// softmpc/controllers/ and the loop of softmpc/sim/loop.py); tests/test_backends.py,
// test_hybrid.py, test_derivatives.py, test_actuated_core.py, test_integrator_backends.py,
// tests/model/contact/test_contact_core.py, tests/controllers/test_compiled_laws.py and tests/sim/test_compiled_loop.py compare the two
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
#include "_core/contact.hpp"
#include "_core/contact_geometry.hpp"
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
#include "_core/spatial_chain.hpp"

namespace py = pybind11;

namespace {

#include "_bindings/core.hpp"
#include "_bindings/contact.hpp"
#include "_bindings/sensitivity.hpp"
#include "_bindings/batch.hpp"

void bind_core(py::module_& module) {
  py::class_<Core>(module, "DynamicsCore")
      .def(py::init<const std::vector<softmpc::core::JointSpec>&, const Eigen::Vector3d&, int,
                    const std::vector<int>&, const std::vector<int>&, const Vector&,
                    const Vector&, const Vector&, std::vector<double>, std::vector<double>,
                    std::vector<double>, double, double>(),
           py::arg("joints"), py::arg("gravity"), py::arg("rigid_joints"), py::arg("kinds"),
           py::arg("coordinates"), py::arg("lengths"), py::arg("stiffness"), py::arg("damping"),
           py::arg("s_series"), py::arg("ds_series"), py::arg("d2s_series"),
           py::arg("series_threshold"), py::arg("square_series_threshold"))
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
           py::arg("viscoelastic") = py::none(), py::arg("contacts") = py::none(),
           "(x, status, substep): `substeps` DP5 steps of size h with the command u held and "
           "optionally a tip force per stage, shape (6 substeps, 2) [N] (3 on a spatial arm); x = (q, q̇, z, w) and "
           "u are the actuator's (None: the ideal torque, x = (q, q̇), u = τ) and the "
           "viscoelastic branches' (None: elastic segments, no w); contacts: the arm's "
           "Contacts with fixed primitives (None: none; see _core/plant.hpp).")
      .def("rollout_sensitivities", &rollout_sensitivities, py::arg("x0"), py::arg("s0"),
           py::arg("u"), py::arg("du"), py::arg("dt"), py::arg("substeps"), py::arg("q_bound"),
           py::arg("dq_bound"), py::arg("actuator") = py::none(),
           py::arg("fields") = std::vector<py::tuple>(),
           py::arg("linear") = std::vector<py::tuple>(),
           "(status, period, X, S): the implicit-midpoint rollout of u (periods, n_u) from x0 and "
           "its sensitivities S = ∂x/∂p from s0 (nx, P), the input's du (periods, n_u, P), "
           "the perturbed plants in fields and the stiffness and damping fields in linear (see "
           "_core/sensitivity.hpp); status NOT_CONVERGED if Newton's method failed.")
      .def("plant_jacobians", &plant_jacobians, py::arg("x"), py::arg("u"),
           py::arg("actuator") = py::none(), py::arg("viscoelastic") = py::none(),
           "(f, ∂f/∂x, ∂f/∂u) of the plant ẋ = f(x, u) driven by the actuator (None: the ideal "
           "torque) and the viscoelastic branches (None: none), analytically (_core/plant.hpp); "
           "ValueError if M is not positive definite.")
      .def("advance_exprb43", &advance_exprb43, py::arg("x"), py::arg("u"), py::arg("dt"),
           py::arg("substeps"), py::arg("tolerance"), py::arg("max_substeps"),
           py::arg("q_bound"), py::arg("dq_bound"), py::arg("actuator") = py::none(),
           py::arg("viscoelastic") = py::none(), py::arg("contacts") = py::none(),
           "(x, status, substeps, substep, stage_q): one control period dt of exprb43 with the "
           "command u held and error-controlled substeps over the whole state x = (q, q̇, z, w) "
           "(actuator None: the ideal torque; viscoelastic None: no w; contacts None: no "
           "Contacts); substep is the failing one (-1 if OK), stage_q "
           "the q at which M(q) failed (NOT_POSITIVE_DEFINITE only; see _core/exprb43.hpp).");
}

#include "_bindings/actuators.hpp"
#include "_bindings/control.hpp"
#include "_bindings/ekf.hpp"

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
        phi.form();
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
  bind_contacts(module);
  bind_core(module);
  bind_actuator(module);
  bind_ekf(module);
  bind_laws(module);
  bind_closed_loop(module);
}
