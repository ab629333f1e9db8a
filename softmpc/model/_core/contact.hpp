// The contacts of a planar arm alone (no rigid joints) with fixed primitives, and their
// generalized force Q = Σ J_xᵀ f (eq. (C4)) that the plant adds to τ (_core/plant.hpp).
// softmpc/model/contact/body.py (ArmContactModel with PlanarArmBody) and force.py are the
// reference: the pairs primitive-major (p = j·n + i), each at its segment's deepest point
// (_core/contact_geometry.hpp), J_x = J_c − [ℓ]× J_ω with J_c the backbone point's Jacobian
// (softmpc.model.kinematics.point_kinematics) and J_ω the tube's angular velocity there,
// ω = −(Σ_{k<i} q̇_k + f q̇_i) ẑ, and the Hunt–Crossley and regularised Coulomb law
// (C1)-(C2). An evaluation allocates nothing; a Contacts holds its work space, so one
// object serves one thread at a time.
#pragma once

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "common.hpp"
#include "contact_geometry.hpp"
#include "half_sinc.hpp"

namespace softmpc::core {

// One contact pair at the last evaluation (ArmContacts' row): gap g [m], contact point x
// [m], normal n towards the arm, the arm's material velocity there [m/s], the force on the
// arm [N] (zero where inactive), whether active, its segment and the deepest point's
// fraction of the segment's length.
struct ContactPair {
  double gap = 0.0;
  Vector3 point = Vector3::Zero(), normal = Vector3::Zero(), velocity = Vector3::Zero(),
          force = Vector3::Zero();
  bool active = false;
  int segment = 0;
  double fraction = 0.0;
};

class Contacts {
 public:
  // A planar arm of segments with `lengths` [m] and tube `radii` [m] (base at the origin,
  // pointing +y, as softmpc.model.kinematics.segment_frames) against `primitives`.
  Contacts(const Vector& lengths, const Vector& radii, std::vector<Primitive> primitives,
           const HalfSinc& half_sinc)
      : n_(static_cast<int>(lengths.size())),
        lengths_(lengths),
        radii_(radii),
        primitives_(std::move(primitives)),
        half_sinc_(half_sinc),
        search_(half_sinc, static_cast<int>(lengths.size())) {
    if (n_ < 1) throw std::invalid_argument("contacts need an arm of at least one segment");
    if (radii_.size() != n_)
      throw std::invalid_argument("radii must have one entry per segment (" +
                                  std::to_string(n_) + "), got " +
                                  std::to_string(radii_.size()));
    for (int i = 0; i < n_; ++i)
      if (!(lengths_[i] > 0.0) || !(radii_[i] > 0.0) || !std::isfinite(lengths_[i]) ||
          !std::isfinite(radii_[i]))
        throw std::invalid_argument("segment " + std::to_string(i) +
                                    ": length and radius must be finite and > 0 [m]");
    arcs_.resize(n_);
    found_.resize(n_);
    pairs_.resize(static_cast<std::size_t>(n_) * primitives_.size());
    q_.setZero(n_);
    phi_.resize(n_);
    base_.resize(n_);
    ends_.resize(n_);
    chords_.resize(n_);
    jacobian_.setZero(3, n_);
    generalized_.setZero(n_);
  }

  int n() const { return n_; }
  int n_pairs() const { return static_cast<int>(pairs_.size()); }
  const std::vector<ContactPair>& pairs() const { return pairs_; }

  // Every pair at (q, q̇) into pairs(), and Q of eq. (C4) into generalized().
  void evaluate(const double* q, const double* dq) {
    kinematics(q);
    generalized_.setZero();
    for (std::size_t j = 0; j < primitives_.size(); ++j) {
      const Primitive& shape = primitives_[j];
      search_.find(arcs_, shape, found_.data());
      for (int i = 0; i < n_; ++i) {
        const ArcContact& c = found_[i];
        ContactPair& pair = pairs_[j * n_ + i];
        pair.gap = c.gap;
        pair.point = c.point;
        pair.normal = c.normal;
        pair.active = c.active;
        pair.segment = i;
        pair.fraction = c.s / arcs_[i].length;
        pair.velocity.setZero();
        pair.force.setZero();
        if (!c.active) continue;
        contact_jacobian(i, pair.fraction, c.point - c.backbone);
        pair.velocity = jacobian_ * Eigen::Map<const Vector>(dq, n_);
        pair.force = force(pair.gap, pair.normal, pair.velocity, shape.law());
        generalized_.noalias() += jacobian_.transpose() * pair.force;
      }
    }
  }

  // Q of the last evaluate(), shape (n,), [N·m].
  const Vector& generalized() const { return generalized_; }

  // τ += Q(q, q̇) of eq. (C4).
  void add_generalized_force(const double* q, const double* dq, double* tau) {
    evaluate(q, dq);
    for (int k = 0; k < n_; ++k) tau[k] += generalized_[k];
  }

 private:
  // The arcs at q (PlanarArmBody.arcs through segment_frames: each frame the previous one
  // times the segment's transform [[R(−q_i), p_i], [0, 1]]) and the sums point_kinematics
  // builds its Jacobians from: φ_i, the segment's base o_{i−1}, its end o_i and ∂chord_i/∂q_i.
  void kinematics(const double* q) {
    Eigen::Matrix2d rotation = Eigen::Matrix2d::Identity();
    Eigen::Vector2d position = Eigen::Vector2d::Zero();
    Eigen::Vector2d base = Eigen::Vector2d::Zero();
    double phi = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double qi = q[i], length = lengths_[i];
      Arc& arc = arcs_[i];
      arc.origin << position, 0.0;
      arc.tangent << rotation.col(1), 0.0;
      arc.bend << rotation.col(0), 0.0;
      arc.curvature = qi / length;
      arc.length = length;
      arc.radius = radii_[i];
      double s, ds, d2s;
      half_sinc_(qi, s, ds, d2s);
      Eigen::Matrix2d turn;
      turn << std::cos(qi), std::sin(qi), -std::sin(qi), std::cos(qi);
      const Eigen::Vector2d chord =
          2.0 * length * s * Eigen::Vector2d(std::sin(qi / 2.0), std::cos(qi / 2.0));
      position = rotation * chord + position;
      rotation = rotation * turn;
      phi_[i] = phi;
      base_[i] = base;
      const double angle = phi + 0.5 * qi, sn = std::sin(angle), cs = std::cos(angle);
      chords_[i] = 2.0 * length * Eigen::Vector2d(ds * sn + 0.5 * s * cs, ds * cs - 0.5 * s * sn);
      base = base + 2.0 * length * s * Eigen::Vector2d(sn, cs);
      ends_[i] = base;
      phi += qi;
    }
    q_ = Eigen::Map<const Vector>(q, n_);
  }

  // J_x of the material point at ℓ from the backbone point at fraction f of segment i into
  // jacobian_ (3, n): J_c (point_kinematics) minus [ℓ]× J_ω column by column.
  void contact_jacobian(int i, double f, const Vector3& lever) {
    const double qi = q_[i], length = lengths_[i];
    double s, ds, d2s;
    half_sinc_(f * qi, s, ds, d2s);
    const double angle = phi_[i] + 0.5 * f * qi, sn = std::sin(angle), cs = std::cos(angle);
    const double chord = 2.0 * f * length * s;
    const Eigen::Vector2d point = base_[i] + Eigen::Vector2d(chord * sn, chord * cs);
    jacobian_.setZero();
    for (int k = 0; k < i; ++k) {
      const Eigen::Vector2d arm = point - ends_[k];
      jacobian_(0, k) = chords_[k][0] + arm[1];
      jacobian_(1, k) = chords_[k][1] - arm[0];
    }
    const double scale = 2.0 * f * length;
    jacobian_(0, i) = scale * (f * ds * sn + 0.5 * f * s * cs);
    jacobian_(1, i) = scale * (f * ds * cs - 0.5 * f * s * sn);
    for (int k = 0; k <= i; ++k) {
      const double omega = k < i ? -1.0 : -f;  // ∂ω_z/∂q̇_k
      jacobian_.col(k) -= lever.cross(Vector3(0.0, 0.0, omega));
    }
  }

  // f of eqs. (C1)-(C2) on the arm at a contact of gap g, normal n, relative velocity v.
  static Vector3 force(double gap, const Vector3& normal, const Vector3& velocity,
                       const ContactLaw& law) {
    const double depth = std::max(-gap, 0.0);
    const double rate = -normal.dot(velocity);
    const Vector3 slip = velocity + rate * normal;
    const double elastic = law.stiffness * depth * std::sqrt(depth);
    const double normal_force = elastic * std::max(1.0 + law.damping * rate, 0.0);
    const double speed =
        std::sqrt(slip.squaredNorm() + law.slip_velocity * law.slip_velocity);
    return normal_force * normal - (law.friction * normal_force / speed) * slip;
  }

  int n_;
  Vector lengths_, radii_;
  std::vector<Primitive> primitives_;
  HalfSinc half_sinc_;
  DeepestPoints search_;
  std::vector<Arc> arcs_;
  std::vector<ArcContact> found_;
  std::vector<ContactPair> pairs_;
  std::vector<double> phi_;                // φ_i = q_0 + … + q_{i−1}
  std::vector<Eigen::Vector2d> base_, ends_, chords_;  // o_{i−1}, o_i, ∂chord_i/∂q_i
  Vector q_;                               // the q of the last kinematics()
  Eigen::Matrix<double, 3, Eigen::Dynamic> jacobian_;
  Vector generalized_;
};

}  // namespace softmpc::core
