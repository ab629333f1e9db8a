// The coordinate layout and its mapping ξ = m(q) (softmpc.model.layout is the reference):
// q holds the rigid robot's joints first, one coordinate each, mapped by the identity
// (ξ_a = q_a, J = 1, J̇ q̇ = 0 there), then each segment's coordinates, mapped by its kind.
//
// This is the one place the core dispatches on a segment's kind. The only kind so far is
// the planar PCC segment (softmpc.model.mapping, eqs. (4)-(5)): one bending angle q_i and
// four joints R P P R with
//
//     ξ_i = [q_i/2, L s(q_i), L s(q_i), q_i/2],   j_i = ∂ξ_i/∂q_i = [1/2, L s', L s', 1/2],
//     J̇ q̇ = [0, L s'' q̇_i², L s'' q̇_i², 0],
//
// so J is block diagonal: an identity block, then one 4-vector j_i per segment. A new kind
// adds its code to SegmentKind, its formulas to evaluate(), its J blocks to the pull-backs
// and its second-order terms (CONTRIBUTING.md, "Recipe: add a segment kind").
#pragma once

#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "common.hpp"
#include "half_sinc.hpp"

namespace softmpc::core {

// A segment's kind (softmpc.model.segments.SegmentKind.core_code).
enum class SegmentKind : int { kPlanarPcc = 0 };

constexpr int kJointsPerSegment = 4;  // R P P R per planar segment (softmpc.model.mapping)

class CoordinateLayout {
 public:
  // rigid: the rigid joints (the identity block); kinds and lengths [m]: one per segment.
  CoordinateLayout(int rigid, const std::vector<int>& kinds, const Vector& lengths,
                   HalfSinc half_sinc)
      : nr_(rigid),
        ns_(static_cast<int>(lengths.size())),
        n_(rigid + static_cast<int>(lengths.size())),
        lengths_(lengths),
        half_sinc_(std::move(half_sinc)) {
    if (rigid < 0)
      throw std::invalid_argument("rigid_joints must be >= 0, got " + std::to_string(rigid));
    if (static_cast<int>(kinds.size()) != ns_)
      throw std::invalid_argument("kinds must have one entry per segment (" +
                                  std::to_string(ns_) + "), got " +
                                  std::to_string(kinds.size()));
    for (const int kind : kinds)
      if (kind != static_cast<int>(SegmentKind::kPlanarPcc))
        throw std::invalid_argument("segment kind must be 0 (planar PCC), got " +
                                    std::to_string(kind));
    segment_jacobian_.setZero(kJointsPerSegment, ns_);
    djac_.setZero(kJointsPerSegment, ns_);
  }

  int n() const { return n_; }             // coordinates: rigid joints, then segments
  int rigid() const { return nr_; }        // rigid joints
  int segments() const { return ns_; }     // segments
  int joints() const { return nr_ + kJointsPerSegment * ns_; }  // nξ
  int row(int i) const { return nr_ + kJointsPerSegment * i; }  // segment i's first joint
  const HalfSinc& half_sinc() const { return half_sinc_; }

  // ξ = m(q), ξ̇ = J q̇ and J̇ q̇ into xi, dxi, acc (nξ entries each); J kept for the
  // pull-backs below.
  void evaluate(const double* q, const double* dq, Vector& xi, Vector& dxi, Vector& acc) {
    for (int a = 0; a < nr_; ++a) {  // the rigid joints: the identity
      xi[a] = q[a];
      dxi[a] = dq[a];
    }
    for (int i = 0; i < ns_; ++i) {
      const double qi = q[nr_ + i], dqi = dq[nr_ + i];
      double s, ds, d2s;
      half_sinc_(qi, s, ds, d2s);
      const double L = lengths_[i];
      const int r = row(i);
      const double chord = L * s, slope = L * ds, curvature = L * d2s * dqi * dqi;
      xi.segment<4>(r) << 0.5 * qi, chord, chord, 0.5 * qi;
      segment_jacobian_.col(i) << 0.5, slope, slope, 0.5;
      dxi.segment<4>(r) << 0.5 * dqi, slope * dqi, slope * dqi, 0.5 * dqi;
      acc.segment<4>(r) << 0.0, curvature, curvature, 0.0;
    }
  }

  // M = Jᵀ B J into mass (n x n) at the J of the last evaluate(), from the upper triangle
  // of B that crba fills.
  //
  // J is block diagonal, one 4-vector j_a per segment, so M_ab = j_aᵀ B_ab j_b over the
  // 4 x 4 blocks of B (half the multiply-adds of the dense Jᵀ B J for two segments, and M
  // exactly symmetric). Blocks with a < b lie in B's upper triangle, and the diagonal
  // blocks are read through their upper triangle. With rigid joints first (J = 1 on them),
  // their block is B's own and the coupling of rigid joint a with segment j is B's row a
  // over j's four joints times j_j (all in the upper triangle, since a precedes j's joints).
  void pull_back_mass(const Matrix& B, Matrix& mass) const {
    for (int a = 0; a < nr_; ++a) {
      for (int b = a; b < nr_; ++b) mass(a, b) = mass(b, a) = B(a, b);
      for (int j = 0; j < ns_; ++j)
        mass(a, nr_ + j) = mass(nr_ + j, a) =
            B.block<1, 4>(a, row(j)).dot(segment_jacobian_.col(j).transpose());
    }
    for (int i = 0; i < ns_; ++i) {
      const Eigen::Vector4d ja = segment_jacobian_.col(i);
      const Eigen::Matrix4d diagonal =
          B.block<4, 4>(row(i), row(i)).selfadjointView<Eigen::Upper>();
      mass(nr_ + i, nr_ + i) = ja.dot(diagonal * ja);
      for (int j = i + 1; j < ns_; ++j) {
        const Eigen::Vector4d jb = segment_jacobian_.col(j);
        mass(nr_ + i, nr_ + j) = mass(nr_ + j, nr_ + i) =
            ja.dot(B.block<4, 4>(row(i), row(j)) * jb);
      }
    }
  }

  // Jᵀ r into out (n entries) for a generalized force r on ξ (nξ entries).
  void pull_back(const Vector& r, Vector& out) const {
    for (int a = 0; a < nr_; ++a) out[a] = r[a];
    for (int i = 0; i < ns_; ++i)
      out[nr_ + i] = segment_jacobian_.col(i).dot(r.segment<4>(row(i)));
  }

  // out += Jᵀ r over the segments' rows (the rigid rows left as they are).
  void add_segment_pull_back(const Vector& r, Vector& out) const {
    for (int i = 0; i < ns_; ++i)
      out[nr_ + i] += segment_jacobian_.col(i).dot(r.segment<4>(row(i)));
  }

  // The mapping's first and second-order terms as nξ x n matrices at (q, q̇, q̈), for the
  // derivatives (docs/derivatives.md): J, ∂ξ̇/∂q = (∂J/∂q_b) q̇_b and ∂ξ̈/∂q =
  // (∂J/∂q_b) q̈_b + ∂(J̇q̇)/∂q_b per column, and ξ̈ = J q̈ + J̇ q̇ (acc: the last J̇ q̇).
  // Only the non-zero entries are written: the matrices must start zero and keep this
  // layout's sparsity (the same entries are written at every call).
  void second_order(const double* q, const double* dq, const double* ddq, const Vector& acc,
                    Matrix& jacobian, Matrix& dxi_dq, Matrix& ddxi_dq, Vector& ddxi) {
    for (int a = 0; a < nr_; ++a) {
      jacobian(a, a) = 1.0;
      ddxi[a] = ddq[a];
    }
    for (int i = 0; i < ns_; ++i) {
      const int a = nr_ + i, r = row(i);
      double s, ds, d2s;
      half_sinc_(q[a], s, ds, d2s);
      const double L = lengths_[i], bend = L * d2s;
      const double third = L * half_sinc_.third(q[a]) * dq[a] * dq[a];
      djac_.col(i) << 0.0, bend, bend, 0.0;
      jacobian.block<4, 1>(r, a) = segment_jacobian_.col(i);
      dxi_dq.block<4, 1>(r, a) = djac_.col(i) * dq[a];
      ddxi_dq.block<4, 1>(r, a) = djac_.col(i) * ddq[a] + Eigen::Vector4d(0.0, third, third, 0.0);
      ddxi.segment<4>(r) = segment_jacobian_.col(i) * ddq[a] + acc.segment<4>(r);
    }
  }

  // out += ∂(Jᵀ r)/∂q at fixed r, the left factor's derivative (after second_order()):
  // diagonal, j'_iᵀ r_i on each segment's coordinate.
  void add_transpose_derivative(const Vector& r, Matrix& out) const {
    for (int i = 0; i < ns_; ++i)
      out(nr_ + i, nr_ + i) += djac_.col(i).dot(r.segment<4>(row(i)));
  }

 private:
  int nr_, ns_, n_;
  Vector lengths_;
  HalfSinc half_sinc_;
  Eigen::Matrix<double, 4, Eigen::Dynamic> segment_jacobian_;  // j_i per column
  Eigen::Matrix<double, 4, Eigen::Dynamic> djac_;              // ∂j_i/∂q_i per column
};

}  // namespace softmpc::core
