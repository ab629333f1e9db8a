// The coordinate layout and its mapping ξ = m(q) (softmpc.model.layout is the reference):
// q holds the rigid robot's joints first, one coordinate each, mapped by the identity
// (ξ_a = q_a, J = 1, J̇ q̇ = 0 there), then each segment's coordinates, mapped by its kind.
//
// This is the one place the core dispatches on a segment's kind. There are two:
//
// - the planar PCC segment (softmpc.model.mapping, eqs. (4)-(5)): one bending angle q_i and
//   four joints R P P R with
//
//       ξ_i = [q_i/2, L s(q_i), L s(q_i), q_i/2],   j_i = ∂ξ_i/∂q_i = [1/2, L s', L s', 1/2],
//       J̇ q̇ = [0, L s'' q̇_i², L s'' q̇_i², 0];
//
// - the spatial PCC segment (softmpc.model.spatial.chain, docs/model.md section 10): two
//   coordinates (bx, by), or three with the elongation e, and eight joints, ξ_i and its
//   first three derivatives by the coordinates from jets (spatial_chain.hpp); J_i is the
//   8 x 2 (8 x 3) gradient block, J̇ q̇ = q̇_iᵀ ∇²ξ_i q̇_i per joint.
//
// So J is block diagonal: an identity block, then one block per segment (joints x
// coordinates) at the segment's first joint row and first coordinate column. A pair of
// planar segments takes the 4-vector products (fixed size); any block with a spatial
// segment the dense ones. A new kind adds its code to SegmentKind, its joints and
// coordinates to the constructor, its formulas to evaluate() and second_order() (its J
// block and its second-order terms; the pull-backs read the blocks) (CONTRIBUTING.md,
// "Recipe: add a segment kind").
#pragma once

#include <array>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "common.hpp"
#include "half_sinc.hpp"
#include "spatial_chain.hpp"

namespace softmpc::core {

// A segment's kind (softmpc.model.segments.SegmentKind.core_code).
enum class SegmentKind : int { kPlanarPcc = 0, kSpatialPcc = 1 };

constexpr int kPlanarJoints = 4;   // R P P R per planar segment (softmpc.model.mapping)
constexpr int kSpatialJoints = 8;  // per spatial segment (softmpc.model.spatial.chain)

// One segment's place in q and in ξ.
struct SegmentBlock {
  SegmentKind kind;
  int coordinates;  // its entries of q: 1 (planar), 2 or 3 (spatial, with e)
  int joints;       // its chain's joints: 4 or 8
  int column;       // its first coordinate in q
  int row;          // its first joint in ξ
  double length;    // its rest length L [m]
};

class CoordinateLayout {
 public:
  // rigid: the rigid joints (the identity block); kinds, coordinates (per segment: 1 for a
  // planar one, 2 or 3 for a spatial one) and lengths [m]: one per segment; half_sinc and
  // square_threshold: the series of s and σ (half_sinc.hpp, spatial_chain.hpp).
  CoordinateLayout(int rigid, const std::vector<int>& kinds, const std::vector<int>& coordinates,
                   const Vector& lengths, HalfSinc half_sinc, double square_threshold)
      : nr_(rigid),
        ns_(static_cast<int>(lengths.size())),
        half_sinc_(std::move(half_sinc)),
        half_angle_(half_sinc_, square_threshold) {
    if (rigid < 0)
      throw std::invalid_argument("rigid_joints must be >= 0, got " + std::to_string(rigid));
    if (static_cast<int>(kinds.size()) != ns_ || static_cast<int>(coordinates.size()) != ns_)
      throw std::invalid_argument("kinds and coordinates must have one entry per segment (" +
                                  std::to_string(ns_) + "), got " +
                                  std::to_string(kinds.size()) + " and " +
                                  std::to_string(coordinates.size()));
    int column = nr_, row = nr_;
    for (int i = 0; i < ns_; ++i) {
      const int kind = kinds[i], c = coordinates[i];
      SegmentBlock block{SegmentKind::kPlanarPcc, c, kPlanarJoints, column, row, lengths[i]};
      if (kind == static_cast<int>(SegmentKind::kPlanarPcc)) {
        if (c != 1)
          throw std::invalid_argument("a planar segment has 1 coordinate, got " +
                                      std::to_string(c) + " for segment " + std::to_string(i));
      } else if (kind == static_cast<int>(SegmentKind::kSpatialPcc)) {
        if (c != 2 && c != 3)
          throw std::invalid_argument("a spatial segment has 2 or 3 coordinates, got " +
                                      std::to_string(c) + " for segment " + std::to_string(i));
        block.kind = SegmentKind::kSpatialPcc;
        block.joints = kSpatialJoints;
        spatial_ = true;
      } else {
        throw std::invalid_argument("segment kind must be 0 (planar PCC) or 1 (spatial PCC), got " +
                                    std::to_string(kind));
      }
      blocks_.push_back(block);
      column += block.coordinates;
      row += block.joints;
    }
    n_ = column;
    nxi_ = row;
    jacobian_.assign(ns_, SegmentJacobian::Zero());
    djac_.setZero(kPlanarJoints, ns_);
    hessians_.resize(ns_);
  }

  int n() const { return n_; }             // coordinates: rigid joints, then the segments'
  int rigid() const { return nr_; }        // rigid joints
  int segments() const { return ns_; }     // segments
  int joints() const { return nxi_; }      // nξ
  int space() const { return spatial_ ? 3 : 2; }  // a tip force's size: (f_x, f_y[, f_z])
  const SegmentBlock& segment(int i) const { return blocks_[i]; }
  const HalfSinc& half_sinc() const { return half_sinc_; }

  // ξ = m(q), ξ̇ = J q̇ and J̇ q̇ into xi, dxi, acc (nξ entries each); J kept for the
  // pull-backs below.
  void evaluate(const double* q, const double* dq, Vector& xi, Vector& dxi, Vector& acc) {
    for (int a = 0; a < nr_; ++a) {  // the rigid joints: the identity
      xi[a] = q[a];
      dxi[a] = dq[a];
    }
    for (int i = 0; i < ns_; ++i) {
      const SegmentBlock& s = blocks_[i];
      const int r = s.row;
      if (s.kind == SegmentKind::kPlanarPcc) {
        const double qi = q[s.column], dqi = dq[s.column];
        double sn, ds, d2s;
        half_sinc_(qi, sn, ds, d2s);
        const double L = s.length;
        const double chord = L * sn, slope = L * ds, curvature = L * d2s * dqi * dqi;
        xi.segment<4>(r) << 0.5 * qi, chord, chord, 0.5 * qi;
        jacobian_[i].col(0).head<4>() << 0.5, slope, slope, 0.5;
        dxi.segment<4>(r) << 0.5 * dqi, slope * dqi, slope * dqi, 0.5 * dqi;
        acc.segment<4>(r) << 0.0, curvature, curvature, 0.0;
        continue;
      }
      std::array<Jet<double, 2>, 8> jets;
      double v[3];
      spatial_jets(s, q, dq, v, jets);
      for (int k = 0; k < kSpatialJoints; ++k) {
        const Jet<double, 2>& jet = jets[k];
        xi[r + k] = jet.value;
        double rate = 0.0, second = 0.0;
        for (int a = 0; a < 3; ++a) {
          rate += jet.grad[a] * v[a];
          for (int b = 0; b < 3; ++b) second += jet.hessian(a, b) * v[a] * v[b];
        }
        for (int a = 0; a < s.coordinates; ++a) jacobian_[i](k, a) = jet.grad[a];
        dxi[r + k] = rate;
        acc[r + k] = second;
      }
    }
  }

  // M = Jᵀ B J into mass (n x n) at the J of the last evaluate(), from the upper triangle
  // of B that crba fills.
  //
  // J is block diagonal, so M_ab = J_aᵀ B_ab J_b over the blocks of B (half the
  // multiply-adds of the dense Jᵀ B J for two planar segments, and M exactly symmetric).
  // Blocks with a < b lie in B's upper triangle, and the diagonal blocks are read through
  // their upper triangle. With rigid joints first (J = 1 on them), their block is B's own
  // and the coupling of rigid joint a with segment j is B's row a over j's joints times J_j
  // (all in the upper triangle, since a precedes j's joints).
  void pull_back_mass(const Matrix& B, Matrix& mass) const {
    for (int a = 0; a < nr_; ++a) {
      for (int b = a; b < nr_; ++b) mass(a, b) = mass(b, a) = B(a, b);
      for (int j = 0; j < ns_; ++j) {
        const SegmentBlock& s = blocks_[j];
        if (s.kind == SegmentKind::kPlanarPcc) {
          mass(a, s.column) = mass(s.column, a) =
              B.block<1, 4>(a, s.row).dot(jacobian_[j].col(0).head<4>().transpose());
          continue;
        }
        for (int c = 0; c < s.coordinates; ++c)
          mass(a, s.column + c) = mass(s.column + c, a) =
              B.row(a).segment(s.row, s.joints).dot(jacobian_[j].col(c).head(s.joints));
      }
    }
    for (int i = 0; i < ns_; ++i) {
      const SegmentBlock& si = blocks_[i];
      if (si.kind == SegmentKind::kPlanarPcc) {
        const Eigen::Vector4d ja = jacobian_[i].col(0).head<4>();
        const Eigen::Matrix4d diagonal =
            B.block<4, 4>(si.row, si.row).selfadjointView<Eigen::Upper>();
        mass(si.column, si.column) = ja.dot(diagonal * ja);
      } else {
        const auto Ji = jacobian_[i].topLeftCorner(si.joints, si.coordinates);
        const BlockMatrix diagonal =
            B.block(si.row, si.row, si.joints, si.joints).selfadjointView<Eigen::Upper>();
        const BlockMatrix BJ = diagonal * Ji;
        for (int a = 0; a < si.coordinates; ++a)
          for (int b = a; b < si.coordinates; ++b)
            mass(si.column + a, si.column + b) = mass(si.column + b, si.column + a) =
                Ji.col(a).dot(BJ.col(b));
      }
      for (int j = i + 1; j < ns_; ++j) {
        const SegmentBlock& sj = blocks_[j];
        if (si.kind == SegmentKind::kPlanarPcc && sj.kind == SegmentKind::kPlanarPcc) {
          const Eigen::Vector4d ja = jacobian_[i].col(0).head<4>();
          const Eigen::Vector4d jb = jacobian_[j].col(0).head<4>();
          mass(si.column, sj.column) = mass(sj.column, si.column) =
              ja.dot(B.block<4, 4>(si.row, sj.row) * jb);
          continue;
        }
        const BlockMatrix BJ = B.block(si.row, sj.row, si.joints, sj.joints) *
                               jacobian_[j].topLeftCorner(sj.joints, sj.coordinates);
        const BlockMatrix coupling =
            jacobian_[i].topLeftCorner(si.joints, si.coordinates).transpose() * BJ;
        mass.block(si.column, sj.column, si.coordinates, sj.coordinates) = coupling;
        mass.block(sj.column, si.column, sj.coordinates, si.coordinates) = coupling.transpose();
      }
    }
  }

  // Jᵀ r into out (n entries) for a generalized force r on ξ (nξ entries).
  void pull_back(const Vector& r, Vector& out) const {
    for (int a = 0; a < nr_; ++a) out[a] = r[a];
    for (int i = 0; i < ns_; ++i) segment_pull_back(i, r, out, false);
  }

  // out += Jᵀ r over the segments' rows (the rigid rows left as they are).
  void add_segment_pull_back(const Vector& r, Vector& out) const {
    for (int i = 0; i < ns_; ++i) segment_pull_back(i, r, out, true);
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
      const SegmentBlock& s = blocks_[i];
      const int a = s.column, r = s.row;
      if (s.kind == SegmentKind::kPlanarPcc) {
        double sn, ds, d2s;
        half_sinc_(q[a], sn, ds, d2s);
        const double L = s.length, bend = L * d2s;
        const double third = L * half_sinc_.third(q[a]) * dq[a] * dq[a];
        const Eigen::Vector4d j = jacobian_[i].col(0).head<4>();
        djac_.col(i) << 0.0, bend, bend, 0.0;
        jacobian.block<4, 1>(r, a) = j;
        dxi_dq.block<4, 1>(r, a) = djac_.col(i) * dq[a];
        ddxi_dq.block<4, 1>(r, a) =
            djac_.col(i) * ddq[a] + Eigen::Vector4d(0.0, third, third, 0.0);
        ddxi.segment<4>(r) = j * ddq[a] + acc.segment<4>(r);
        continue;
      }
      std::array<Jet<double, 3>, 8> jets;
      double v[3], w[3] = {ddq[a], ddq[a + 1], s.coordinates == 3 ? ddq[a + 2] : 0.0};
      spatial_jets(s, q, dq, v, jets);
      for (int k = 0; k < kSpatialJoints; ++k) {
        const Jet<double, 3>& jet = jets[k];
        double acceleration = acc[r + k];
        for (int c = 0; c < s.coordinates; ++c) {
          double rate = 0.0, second = 0.0;
          for (int b = 0; b < 3; ++b) {
            const double hessian = jet.hessian(c, b);
            rate += hessian * v[b];
            second += hessian * w[b];
            for (int d = 0; d < 3; ++d) second += jet.third_derivative(b, d, c) * v[b] * v[d];
            hessians_[i][k](c, b) = hessian;
          }
          jacobian(r + k, a + c) = jet.grad[c];
          dxi_dq(r + k, a + c) = rate;
          ddxi_dq(r + k, a + c) = second;
          acceleration += jet.grad[c] * w[c];
        }
        ddxi[r + k] = acceleration;
      }
    }
  }

  // out += ∂(Jᵀ r)/∂q at fixed r, the left factor's derivative (after second_order()):
  // block diagonal, Σ_k r_k ∇²ξ_k on each segment's coordinates (j'_iᵀ r_i on a planar one).
  void add_transpose_derivative(const Vector& r, Matrix& out) const {
    for (int i = 0; i < ns_; ++i) {
      const SegmentBlock& s = blocks_[i];
      if (s.kind == SegmentKind::kPlanarPcc) {
        out(s.column, s.column) += djac_.col(i).dot(r.segment<4>(s.row));
        continue;
      }
      for (int k = 0; k < kSpatialJoints; ++k)
        out.block(s.column, s.column, s.coordinates, s.coordinates) +=
            r[s.row + k] * hessians_[i][k].topLeftCorner(s.coordinates, s.coordinates);
    }
  }

 private:
  using SegmentJacobian = Eigen::Matrix<double, kSpatialJoints, 3>;  // a block of J, padded
  using BlockMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor,
                                    kSpatialJoints, kSpatialJoints>;

  // A spatial segment's ξ as jets at its (bx, by, e) in q, and its rates (bx, by, e)
  // into v (e = 0 where it has none).
  template <int O>
  void spatial_jets(const SegmentBlock& s, const double* q, const double* dq, double v[3],
                    std::array<Jet<double, O>, 8>& jets) const {
    const double* b = q + s.column;
    const double* db = dq + s.column;
    const bool elongates = s.coordinates == 3;
    v[0] = db[0];
    v[1] = db[1];
    v[2] = elongates ? db[2] : 0.0;
    spatial_joint_jets<O>(b[0], b[1], elongates ? b[2] : 0.0, s.length, half_angle_, jets);
  }

  // out_i (+)= J_iᵀ r_i on segment i's coordinates.
  void segment_pull_back(int i, const Vector& r, Vector& out, bool add) const {
    const SegmentBlock& s = blocks_[i];
    if (s.kind == SegmentKind::kPlanarPcc) {
      const double value = jacobian_[i].col(0).head<4>().dot(r.segment<4>(s.row));
      out[s.column] = add ? out[s.column] + value : value;
      return;
    }
    for (int c = 0; c < s.coordinates; ++c) {
      const double value = jacobian_[i].col(c).dot(r.segment<kSpatialJoints>(s.row));
      out[s.column + c] = add ? out[s.column + c] + value : value;
    }
  }

  int nr_, ns_, n_ = 0, nxi_ = 0;
  bool spatial_ = false;  // some segment is spatial
  std::vector<SegmentBlock> blocks_;
  HalfSinc half_sinc_;
  HalfAngle half_angle_;
  std::vector<SegmentJacobian, Eigen::aligned_allocator<SegmentJacobian>> jacobian_;  // J_i
  Eigen::Matrix<double, kPlanarJoints, Eigen::Dynamic> djac_;  // ∂j_i/∂q_i (planar segments)
  std::vector<std::array<Eigen::Matrix3d, kSpatialJoints>> hessians_;  // ∇²ξ_k (spatial)
};

}  // namespace softmpc::core
