// A fragment of softmpc/model/_dynamics_core.cpp, included within its anonymous namespace
// after _bindings/core.hpp: the Contacts of a planar arm with fixed primitives
// (_core/contact.hpp), built by softmpc.model.backends.compiled.core_contacts and handed
// to the period integrators (advance_dp5, advance_exprb43).
#pragma once

using softmpc::core::Contacts;

// A primitive from its tuple (kind, position (3,), rotation (3, 3), dimensions (3,),
// (stiffness, damping, friction, slip_velocity)), every entry checked.
softmpc::core::Primitive primitive_from(const py::handle& item, std::size_t j) {
  const std::string where = "primitives[" + std::to_string(j) + "]";
  const auto entries = py::reinterpret_borrow<py::tuple>(item);
  if (entries.size() != 5)
    throw std::invalid_argument(where +
                                " must be (kind, position, rotation, dimensions, law), got " +
                                std::to_string(entries.size()) + " entries");
  const auto name = entries[0].cast<std::string>();
  softmpc::core::ShapeKind kind;
  if (name == "plane") {
    kind = softmpc::core::ShapeKind::kPlane;
  } else if (name == "sphere") {
    kind = softmpc::core::ShapeKind::kSphere;
  } else if (name == "cylinder") {
    kind = softmpc::core::ShapeKind::kCylinder;
  } else if (name == "box") {
    kind = softmpc::core::ShapeKind::kBox;
  } else {
    throw std::invalid_argument(where + " kind must be 'plane', 'sphere', 'cylinder' or 'box', "
                                "got '" + name + "'");
  }
  const auto vector3 = [&](int entry, const char* field) {
    const auto value = entries[entry].cast<Array>();
    const double* data = vector_data(value, 3, (where + " " + field).c_str());
    return softmpc::core::Vector3(data[0], data[1], data[2]);
  };
  const softmpc::core::Vector3 position = vector3(1, "position");
  const auto rotation_array = entries[2].cast<Array>();
  if (rotation_array.ndim() != 2 || rotation_array.shape(0) != 3 || rotation_array.shape(1) != 3)
    throw std::invalid_argument(where + " rotation must have shape (3, 3)");
  softmpc::core::Matrix3 rotation;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) rotation(r, c) = rotation_array.at(r, c);
  const double orthogonality =
      (rotation.transpose() * rotation - softmpc::core::Matrix3::Identity()).cwiseAbs().maxCoeff();
  if (!(orthogonality <= 1e-9) || !(std::abs(rotation.determinant() - 1.0) <= 1e-9))
    throw std::invalid_argument(where + " rotation must be a rotation matrix (RᵀR = I, det R = 1)");
  const softmpc::core::Vector3 dimensions = vector3(3, "dimensions");
  const int sizes = kind == softmpc::core::ShapeKind::kPlane    ? 0
                    : kind == softmpc::core::ShapeKind::kBox    ? 3
                    : kind == softmpc::core::ShapeKind::kSphere ? 1
                                                                : 2;
  for (int i = 0; i < sizes; ++i)
    if (!(dimensions[i] > 0.0) || (std::isinf(dimensions[i]) && !(i == 1 && sizes == 2)))
      throw std::invalid_argument(where + " dimensions[" + std::to_string(i) +
                                  "] must be finite and > 0 [m] (a cylinder's length may be "
                                  "inf), got " + std::to_string(dimensions[i]));
  const auto law_array = entries[4].cast<Array>();
  const double* law = vector_data(law_array, 4, (where + " law").c_str());
  if (!(law[0] > 0.0) || !(law[1] >= 0.0) || !(law[2] >= 0.0) || !(law[3] > 0.0) ||
      !std::isfinite(law[0] + law[1] + law[2] + law[3]))
    throw std::invalid_argument(where + " law (stiffness, damping, friction, slip_velocity) "
                                "must be finite with stiffness and slip_velocity > 0 and "
                                "damping and friction >= 0");
  if (!position.allFinite()) throw std::invalid_argument(where + " position must be finite");
  return {kind, position, rotation, dimensions, {law[0], law[1], law[2], law[3]}};
}

// q and q̇ of a planar arm of n segments: shape (n,) and finite.
std::pair<const double*, const double*> contact_state(const Contacts& contacts, const Array& q,
                                                      const Array& dq) {
  const auto n = contacts.n();
  const double* q_data = vector_data(q, n, "q");
  const double* dq_data = vector_data(dq, n, "dq");
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(q_data[i]) || !std::isfinite(dq_data[i]))
      throw std::invalid_argument("q and dq must be finite");
  return {q_data, dq_data};
}

py::dict evaluate_contacts(Contacts& contacts, const Array& q, const Array& dq) {
  const auto [q_data, dq_data] = contact_state(contacts, q, dq);
  contacts.evaluate(q_data, dq_data);
  const py::ssize_t k = contacts.n_pairs();
  py::array_t<double> gap(k), fraction(k);
  py::array_t<double> point({k, py::ssize_t{3}}), normal({k, py::ssize_t{3}}),
      velocity({k, py::ssize_t{3}}), force({k, py::ssize_t{3}});
  py::array_t<bool> active(k);
  py::array_t<std::int64_t> segment(k);
  const auto& pairs = contacts.pairs();
  for (py::ssize_t p = 0; p < k; ++p) {
    const auto& pair = pairs[p];
    gap.mutable_at(p) = pair.gap;
    fraction.mutable_at(p) = pair.fraction;
    active.mutable_at(p) = pair.active;
    segment.mutable_at(p) = pair.segment;
    for (int a = 0; a < 3; ++a) {
      point.mutable_at(p, a) = pair.point[a];
      normal.mutable_at(p, a) = pair.normal[a];
      velocity.mutable_at(p, a) = pair.velocity[a];
      force.mutable_at(p, a) = pair.force[a];
    }
  }
  py::dict out;
  out["gap"] = gap;
  out["point"] = point;
  out["normal"] = normal;
  out["velocity"] = velocity;
  out["force"] = force;
  out["active"] = active;
  out["segment"] = segment;
  out["fraction"] = fraction;
  return out;
}

void bind_contacts(py::module_& module) {
  py::class_<Contacts>(module, "Contacts")
      .def(py::init([](const Vector& lengths, const Vector& radii, const py::sequence& primitives,
                       std::vector<double> s_series, std::vector<double> ds_series,
                       std::vector<double> d2s_series, double series_threshold) {
             std::vector<softmpc::core::Primitive> shapes;
             for (std::size_t j = 0; j < primitives.size(); ++j)
               shapes.push_back(primitive_from(primitives[j], j));
             return std::make_unique<Contacts>(
                 lengths, radii, std::move(shapes),
                 softmpc::core::HalfSinc(std::move(s_series), std::move(ds_series),
                                         std::move(d2s_series), series_threshold));
           }),
           py::arg("lengths"), py::arg("radii"), py::arg("primitives"), py::arg("s_series"),
           py::arg("ds_series"), py::arg("d2s_series"), py::arg("series_threshold"),
           "The contacts of a planar arm (segment lengths and tube radii [m]) with fixed "
           "primitives, each (kind, position, rotation, dimensions, (stiffness, damping, "
           "friction, slip_velocity)); see _core/contact.hpp.")
      .def_property_readonly("n", &Contacts::n)
      .def_property_readonly("n_pairs", &Contacts::n_pairs)
      .def(
          "generalized_force",
          [](Contacts& contacts, const Array& q, const Array& dq) {
            const auto [q_data, dq_data] = contact_state(contacts, q, dq);
            py::array_t<double> out(contacts.n());
            std::fill_n(out.mutable_data(), contacts.n(), 0.0);
            contacts.add_generalized_force(q_data, dq_data, out.mutable_data());
            return out;
          },
          py::arg("q"), py::arg("dq"), "Q = Σ J_xᵀ f (eq. (C4)) at (q, q̇), shape (n,) [N·m].")
      .def("evaluate", &evaluate_contacts, py::arg("q"), py::arg("dq"),
           "Every pair at (q, q̇), primitive-major: a dict of ArmContacts' fields (gap, point, "
           "normal, velocity, force, active, segment, fraction).");
}
