// The geometry of the arm's contacts with fixed primitives: the primitives' exact signed
// distances φ and normals n = ∇φ, the segments' arcs as swept spheres (eq. (G1)) and each
// arc's deepest point against a primitive (eqs. (G2)-(G3)) behind the bounding-sphere broad
// phase. softmpc/model/contact/geometry.py is the reference: the same samples, Illinois
// iteration, golden sections (in lockstep over one primitive's creased arcs, as its
// vectorised loop runs them), junction rule and contact point; docs/contact.md has the
// equations.
#pragma once

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "half_sinc.hpp"

namespace softmpc::core {

using Vector3 = Eigen::Vector3d;
using Matrix3 = Eigen::Matrix3d;

// The search's constants (softmpc.model.contact.geometry: SAMPLES, MAX_ITERATIONS,
// TOLERANCE, _FLAT).
constexpr int kArcSamples = 8;             // intervals of the first search (9 samples)
constexpr int kSearchIterations = 40;      // Illinois steps at most (golden: 4 times as many)
constexpr double kSearchTolerance = 1e-13;  // [m], the bracket of s* at which a search stops
constexpr double kFlatSlope = 1e-12;       // |h'| below this at a junction is h' = 0

enum class ShapeKind { kPlane, kSphere, kCylinder, kBox };

// The parameters of the contact law (eqs. (C1)-(C2)): k [N/m^1.5], d [s/m], μ, v_s [m/s].
struct ContactLaw {
  double stiffness = 0.0, damping = 0.0, friction = 0.0, slip_velocity = 0.0;
};

// φ(x) [m] (negative inside) and the unit outward normal n = ∇φ.
struct Distance {
  double phi;
  Vector3 normal;
};

// The signed distance of an axis-aligned box in D dimensions (_box_distance): excess =
// |p| − half extents, signs the octant of p; the gradient into `grad`.
template <int D>
double box_distance(const double (&excess)[D], const double (&signs)[D], double (&grad)[D]) {
  double outside[D];
  double squares = 0.0, inner = excess[0];
  int face = 0;
  for (int i = 0; i < D; ++i) {
    outside[i] = std::max(excess[i], 0.0);
    squares += outside[i] * outside[i];
    if (excess[i] > inner) {  // the first largest, as argmax
      inner = excess[i];
      face = i;
    }
  }
  const double norm = std::sqrt(squares);
  if (inner > 0.0) {
    for (int i = 0; i < D; ++i) grad[i] = outside[i] / norm * signs[i];
    return norm;
  }
  for (int i = 0; i < D; ++i) grad[i] = 0.0;
  grad[face] = signs[face];
  return inner;
}

// A fixed primitive in its placement (origin x, rotation R whose columns are its axes; its
// canonical form as softmpc.model.contact.shapes describes it) with its contact law.
// `dimensions`: a sphere's (radius, -, -), a cylinder's (radius, length or inf, -), a box's
// half extents [m]; a plane has none.
class Primitive {
 public:
  Primitive(ShapeKind kind, const Vector3& position, const Matrix3& rotation,
            const Vector3& dimensions, const ContactLaw& law)
      : kind_(kind), position_(position), rotation_(rotation), dimensions_(dimensions),
        law_(law) {}

  const ContactLaw& law() const { return law_; }

  // φ and n at a world point (signed_distance).
  Distance signed_distance(const Vector3& x) const {
    Distance d = local_distance(rotation_.transpose() * (x - position_));
    d.normal = rotation_ * d.normal;
    return d;
  }

 private:
  // φ and n in the primitive's own frame (local_signed_distance).
  Distance local_distance(const Vector3& p) const {
    switch (kind_) {
      case ShapeKind::kPlane:
        return {p.z(), Vector3::UnitZ()};
      case ShapeKind::kSphere: {
        const double rho = std::sqrt(p.x() * p.x() + p.y() * p.y() + p.z() * p.z());
        return {rho - dimensions_[0], rho > 0.0 ? Vector3(p / rho) : Vector3::UnitZ()};
      }
      case ShapeKind::kCylinder: {
        const double rho = std::hypot(p.x(), p.y());
        const Vector3 radial = rho > 0.0 ? Vector3(p.x() / rho, p.y() / rho, 0.0)
                                         : Vector3::UnitX();
        if (std::isinf(dimensions_[1])) return {rho - dimensions_[0], radial};
        const double excess[2] = {rho - dimensions_[0], std::abs(p.z()) - 0.5 * dimensions_[1]};
        const double signs[2] = {1.0, p.z() >= 0.0 ? 1.0 : -1.0};
        double grad[2];
        const double phi = box_distance<2>(excess, signs, grad);
        Vector3 normal = grad[0] * radial;
        normal.z() += grad[1];
        return {phi, normal};
      }
      case ShapeKind::kBox:
      default: {
        double excess[3], signs[3], grad[3];
        for (int i = 0; i < 3; ++i) {
          excess[i] = std::abs(p[i]) - dimensions_[i];
          signs[i] = p[i] >= 0.0 ? 1.0 : -1.0;
        }
        const double phi = box_distance<3>(excess, signs, grad);
        return {phi, Vector3(grad[0], grad[1], grad[2])};
      }
    }
  }

  ShapeKind kind_;
  Vector3 position_;
  Matrix3 rotation_;
  Vector3 dimensions_;
  ContactLaw law_;
};

// A segment's arc (BodyArcs' row): start o, unit tangent t, the unit normal b it bends
// towards, curvature κ [1/m], length L [m] and tube radius r [m].
struct Arc {
  Vector3 origin, tangent, bend;
  double curvature = 0.0, length = 0.0, radius = 0.0;
};

// The tube's gap h(s) = φ(p(s)) − r, its slope h'(s) = n·t(s), p(s) and n there.
struct ArcSample {
  double gap, slope;
  Vector3 point, normal;
};

// The deepest point of one arc against one primitive (ArcContacts' row): s*, h(s*) (a lower
// bound of the gap where the broad phase skipped the arc), h'(s*), p(s*), n and the contact
// point p(s*) − (r + g/2) n; active when it penetrates and the contact is this arc's (G3).
struct ArcContact {
  double s = 0.0, gap = 0.0, slope = 0.0;
  Vector3 backbone, normal, point;
  bool active = false;
};

// Each arc's deepest point against a primitive (deepest_points), with the work space of its
// golden sections allocated once.
class DeepestPoints {
 public:
  DeepestPoints(HalfSinc half_sinc, int arcs) : half_sinc_(std::move(half_sinc)) {
    for (std::vector<double>* v : {&a_, &b_, &c_, &d_, &hc_, &hd_}) v->resize(arcs);
    rows_.resize(arcs);
    near_.resize(arcs);
  }

  // p(s) and t(s) of eq. (G1) on an arc (arc_points).
  void arc_point(const Arc& arc, double s, Vector3& point, Vector3& tangent) const {
    const double x = arc.curvature * s;
    double sigma, unused1, unused2;
    half_sinc_(x, sigma, unused1, unused2);
    const double chord = 2.0 * s * sigma;
    point = arc.origin + chord * (std::cos(0.5 * x) * arc.tangent + std::sin(0.5 * x) * arc.bend);
    tangent = std::cos(x) * arc.tangent + std::sin(x) * arc.bend;
  }

  ArcSample sample(const Arc& arc, const Primitive& shape, double s) const {
    Vector3 point, tangent;
    arc_point(arc, s, point, tangent);
    const Distance d = shape.signed_distance(point);
    const double slope = d.normal[0] * tangent[0] + d.normal[1] * tangent[1] +
                         d.normal[2] * tangent[2];
    return {d.phi - arc.radius, slope, point, d.normal};
  }

  // The deepest point of each of `arcs` against `shape` into out[0..arcs.size()); arc i
  // continues into arc i+1 except the last (a planar arm's junctions, the rule (G3)).
  void find(const std::vector<Arc>& arcs, const Primitive& shape, ArcContact* out) {
    const int k = static_cast<int>(arcs.size());
    int creased = 0;
    for (int i = 0; i < k; ++i) {
      const Arc& arc = arcs[i];
      ArcContact& c = out[i];
      const double half = 0.5 * arc.length;
      Vector3 tangent;
      arc_point(arc, half, c.backbone, tangent);
      const Distance bound = shape.signed_distance(c.backbone);
      c.s = half;
      c.gap = bound.phi - half - arc.radius;  // φ is 1-Lipschitz: the gap is at least this
      c.normal = bound.normal;
      c.active = false;
      near_[i] = c.gap <= 0.0;  // the broad phase
      if (near_[i]) c.s = first_search(arc, shape, i, creased);
    }
    golden(arcs, shape, creased, out);
    for (int i = 0; i < k; ++i) {
      const Arc& arc = arcs[i];
      ArcContact& c = out[i];
      if (near_[i]) {
        const ArcSample at = sample(arc, shape, c.s);
        c.gap = at.gap;
        c.slope = at.slope;
        c.backbone = at.point;
        c.normal = at.normal;
        const bool followed = i + 1 < k, preceded = i > 0;
        // A junction itself (h' = 0 there, to round-off) is the next arc's.
        const bool handed_on = (c.s >= arc.length && followed && c.slope < kFlatSlope) ||
                               (c.s <= 0.0 && preceded && c.slope > kFlatSlope);
        c.active = c.gap < 0.0 && !handed_on;
      }
      c.point = c.backbone - (arc.radius + 0.5 * c.gap) * c.normal;
    }
  }

 private:
  // The 9 samples, then Illinois on h' where it changes sign beside the lowest one (_search);
  // a crease of φ (no sign change inside) is queued for golden sections as row `creased`.
  double first_search(const Arc& arc, const Primitive& shape, int row, int& creased) {
    double s_grid[kArcSamples + 1], h[kArcSamples + 1], dh[kArcSamples + 1];
    int j = 0;
    for (int m = 0; m <= kArcSamples; ++m) {
      s_grid[m] = arc.length * (m * (1.0 / kArcSamples));
      const ArcSample at = sample(arc, shape, s_grid[m]);
      h[m] = at.gap;
      dh[m] = at.slope;
      if (h[m] < h[j]) j = m;  // the first lowest, as argmin
    }
    const int left = dh[j] > 0.0 ? std::max(j - 1, 0) : j;
    const int right = dh[j] > 0.0 ? j : std::min(j + 1, kArcSamples);
    double s = s_grid[j];
    if (dh[left] < 0.0 && dh[right] > 0.0) {
      s = illinois(arc, shape, s_grid[left], s_grid[right], dh[left], dh[right]);
    } else if (j > 0 && j < kArcSamples) {
      rows_[creased] = row;
      a_[creased] = s_grid[j - 1];
      b_[creased] = s_grid[j + 1];
      ++creased;
    }
    return s;
  }

  // The root of h' in [a, b] (h'(a) < 0 < h'(b)) by the Illinois variant of regula falsi.
  double illinois(const Arc& arc, const Primitive& shape, double a, double b, double ga,
                  double gb) const {
    int side = 0;  // which end moved last: -1 a, +1 b
    double c = 0.5 * (a + b);
    for (int it = 0; it < kSearchIterations && b - a > kSearchTolerance; ++it) {
      c = std::min(std::max(b - gb * (b - a) / (gb - ga), a), b);
      const double gc = sample(arc, shape, c).slope;
      const bool move_b = gc > 0.0, move_a = gc < 0.0;
      if (move_b && side == 1) ga *= 0.5;
      if (move_a && side == -1) gb *= 0.5;
      if (move_b) b = c, gb = gc;
      if (move_a) a = c, ga = gc;
      if (gc == 0.0 || std::abs(gc) < 1e-15) a = b = c;
      side = move_b ? 1 : (move_a ? -1 : side);
    }
    return b - a > kSearchTolerance ? c : 0.5 * (a + b);
  }

  // The minimisers of h on the queued rows' brackets by golden sections, all rows in
  // lockstep until every bracket is within the tolerance (_golden); into out[row].s.
  void golden(const std::vector<Arc>& arcs, const Primitive& shape, int count,
              ArcContact* out) {
    if (count == 0) return;
    const double ratio = 0.5 * (std::sqrt(5.0) - 1.0);
    const auto h = [&](int m, double s) { return sample(arcs[rows_[m]], shape, s).gap; };
    for (int m = 0; m < count; ++m) {
      c_[m] = b_[m] - ratio * (b_[m] - a_[m]);
      d_[m] = a_[m] + ratio * (b_[m] - a_[m]);
      hc_[m] = h(m, c_[m]);
      hd_[m] = h(m, d_[m]);
    }
    for (int it = 0; it < 4 * kSearchIterations; ++it) {
      bool closed = true;
      for (int m = 0; m < count; ++m) closed = closed && b_[m] - a_[m] <= kSearchTolerance;
      if (closed) break;
      for (int m = 0; m < count; ++m) {
        const bool left = hc_[m] < hd_[m];  // the minimum is in [a, d]
        if (left) {
          b_[m] = d_[m];
          d_[m] = c_[m];
          c_[m] = b_[m] - ratio * (b_[m] - a_[m]);
          const double fresh = h(m, c_[m]);
          hd_[m] = hc_[m];
          hc_[m] = fresh;
        } else {
          a_[m] = c_[m];
          c_[m] = d_[m];
          d_[m] = a_[m] + ratio * (b_[m] - a_[m]);
          const double fresh = h(m, d_[m]);
          hc_[m] = hd_[m];
          hd_[m] = fresh;
        }
      }
    }
    for (int m = 0; m < count; ++m) out[rows_[m]].s = 0.5 * (a_[m] + b_[m]);
  }

  HalfSinc half_sinc_;
  std::vector<double> a_, b_, c_, d_, hc_, hd_;
  std::vector<int> rows_;   // the arc of each queued row
  std::vector<char> near_;  // whether each arc passed the broad phase
};

}  // namespace softmpc::core
