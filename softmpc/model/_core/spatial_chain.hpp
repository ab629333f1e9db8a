// The mapping of a spatial PCC segment onto its eight-joint chain (softmpc/model/spatial/
// chain.py is the reference, docs/model.md section 10 the derivation): with θ² = w =
// bx² + by², σ(w) = sin(θ/2)/θ and κ(w) = (1 − cos(θ/2))/θ² = σ(w/4)²/2,
//
//     α = atan2(bx σ, 1 − bx² κ),  β = asin(−bx by κ),  γ = atan2(−by σ, 1 − by² κ),
//     ℓ = L (1 + e) σ,             ξ = [α, β, γ, ℓ, ℓ, α, β, γ],
//
// and its first three derivatives by (bx, by, e), from jets: a value and its gradient,
// Hessian and third derivatives in three variables, propagated by the product rule and
// Faà di Bruno's formula (softmpc/model/spatial/jet.py, whose operations these are, atan2
// the imaginary part of a complex logarithm as there). σ and its w-derivatives come from the
// half-sinc series in w below the square series' threshold and from the half-sinc's closed
// forms above it (softmpc/model/spatial/half_angle.py), so ξ and its derivatives are exact
// at b = 0.
#pragma once

#include <array>
#include <cmath>
#include <complex>
#include <utility>
#include <vector>

#include "half_sinc.hpp"

namespace softmpc::core {

constexpr int kJetVariables = 3;  // (bx, by, e)

// A value and its derivatives up to Order (1-3) by the three variables; T is double or
// std::complex<double>. The derivatives are symmetric in their indices, so only the entries
// with sorted indices (i <= j <= k) are computed and read (hessian(), third_derivative());
// the arrays are sized to Order.
template <typename T, int Order>
struct Jet {
  T value{};
  std::array<T, 3> grad{};
  std::array<std::array<T, 3>, (Order >= 2 ? 3 : 0)> hess{};
  std::array<std::array<std::array<T, 3>, 3>, (Order >= 3 ? 3 : 0)> third{};

  static Jet variable(double x, int i) {
    Jet jet;
    jet.value = x;
    jet.grad[i] = 1.0;
    return jet;
  }

  // ∂²f/∂x_a∂x_b and ∂³f/∂x_a∂x_b∂x_c, any order of the indices.
  T hessian(int a, int b) const { return a <= b ? hess[a][b] : hess[b][a]; }
  T third_derivative(int a, int b, int c) const {
    if (a > b) std::swap(a, b);
    if (b > c) std::swap(b, c);
    if (a > b) std::swap(a, b);
    return third[a][b][c];
  }
};

template <typename T, int O>
Jet<T, O> operator+(Jet<T, O> u, const Jet<T, O>& v) {
  u.value += v.value;
  for (int i = 0; i < 3; ++i) {
    u.grad[i] += v.grad[i];
    if constexpr (O >= 2)
      for (int j = i; j < 3; ++j) {
        u.hess[i][j] += v.hess[i][j];
        if constexpr (O >= 3)
          for (int k = j; k < 3; ++k) u.third[i][j][k] += v.third[i][j][k];
      }
  }
  return u;
}

// A constant times a jet (every derivative scaled).
template <typename T, int O, typename C>
Jet<T, O> scaled(Jet<T, O> u, C c) {
  u.value *= c;
  for (int i = 0; i < 3; ++i) {
    u.grad[i] *= c;
    if constexpr (O >= 2)
      for (int j = i; j < 3; ++j) {
        u.hess[i][j] *= c;
        if constexpr (O >= 3)
          for (int k = j; k < 3; ++k) u.third[i][j][k] *= c;
      }
  }
  return u;
}

// A constant plus a jet (the value moves only).
template <typename T, int O>
Jet<T, O> shifted(Jet<T, O> u, T c) {
  u.value += c;
  return u;
}

template <typename T, int O>
Jet<T, O> operator*(const Jet<T, O>& u, const Jet<T, O>& v) {
  Jet<T, O> w;
  w.value = u.value * v.value;
  for (int i = 0; i < 3; ++i) w.grad[i] = u.value * v.grad[i] + v.value * u.grad[i];
  if constexpr (O >= 2)
    for (int i = 0; i < 3; ++i)
      for (int j = i; j < 3; ++j) {
        w.hess[i][j] = u.value * v.hess[i][j] + v.value * u.hess[i][j] +
                       u.grad[i] * v.grad[j] + v.grad[i] * u.grad[j];
        if constexpr (O >= 3)
          for (int k = j; k < 3; ++k)
            w.third[i][j][k] = u.value * v.third[i][j][k] + v.value * u.third[i][j][k] +
                               u.hess[i][j] * v.grad[k] + u.hess[i][k] * v.grad[j] +
                               u.hess[j][k] * v.grad[i] + v.hess[i][j] * u.grad[k] +
                               v.hess[i][k] * u.grad[j] + v.hess[j][k] * u.grad[i];
      }
  return w;
}

// f(u) from f and its first three derivatives at u.value (Faà di Bruno to third order).
template <typename T, int O>
Jet<T, O> compose(const Jet<T, O>& u, T f0, T f1, T f2, T f3) {
  Jet<T, O> w;
  w.value = f0;
  const auto& g = u.grad;
  for (int i = 0; i < 3; ++i) w.grad[i] = f1 * g[i];
  if constexpr (O >= 2)
    for (int i = 0; i < 3; ++i)
      for (int j = i; j < 3; ++j) {
        w.hess[i][j] = f2 * g[i] * g[j] + f1 * u.hess[i][j];
        if constexpr (O >= 3)
          for (int k = j; k < 3; ++k)
            w.third[i][j][k] =
                f3 * g[i] * g[j] * g[k] +
                f2 * (u.hess[i][j] * g[k] + u.hess[i][k] * g[j] + u.hess[j][k] * g[i]) +
                f1 * u.third[i][j][k];
      }
  return w;
}

// atan2(y, x) [rad]: the imaginary part of log(x + i y) (jet.py's arctan2).
template <int O>
Jet<double, O> atan2(const Jet<double, O>& y, const Jet<double, O>& x) {
  using C = std::complex<double>;
  Jet<C, O> z;
  z.value = C(x.value, y.value);
  for (int i = 0; i < 3; ++i) {
    z.grad[i] = C(x.grad[i], y.grad[i]);
    if constexpr (O >= 2)
      for (int j = i; j < 3; ++j) {
        z.hess[i][j] = C(x.hess[i][j], y.hess[i][j]);
        if constexpr (O >= 3)
          for (int k = j; k < 3; ++k) z.third[i][j][k] = C(x.third[i][j][k], y.third[i][j][k]);
      }
  }
  const C inv = 1.0 / z.value;
  const Jet<C, O> log = compose(z, std::log(z.value), inv, -(inv * inv), 2.0 * inv * inv * inv);
  Jet<double, O> out;
  out.value = log.value.imag();
  for (int i = 0; i < 3; ++i) {
    out.grad[i] = log.grad[i].imag();
    if constexpr (O >= 2)
      for (int j = i; j < 3; ++j) {
        out.hess[i][j] = log.hess[i][j].imag();
        if constexpr (O >= 3)
          for (int k = j; k < 3; ++k) out.third[i][j][k] = log.third[i][j][k].imag();
      }
  }
  return out;
}

// asin(x) [rad], |x| < 1 (jet.py's arcsin).
template <int O>
Jet<double, O> asin(const Jet<double, O>& x) {
  const double v = x.value, r = 1.0 / (1.0 - v * v), root = std::sqrt(r);
  return compose(x, std::asin(v), root, v * r * root, (1.0 + 2.0 * v * v) * r * r * root);
}

// σ(w) = sin(√w/2)/√w and its first three w-derivatives (half_angle.half_sinc_of_square):
// below the square series' threshold θ_s (w < θ_s²) the half-sinc series' polynomial in
// u = w and its derivatives, above it the half-sinc's closed forms through
// σ_w = s′/(2θ), σ_ww = (s″ − s′/θ)/(4θ²), σ_www = (s‴ − 3 s″/θ + 3 s′/θ²)/(8θ³).
class HalfAngle {
 public:
  // half_sinc: the half-sinc (its series' coefficients are σ's: s(θ) = P(θ²));
  // square_threshold: θ_s [rad] (softmpc.model.spatial.half_angle.SQUARE_SERIES_THRESHOLD).
  HalfAngle(const HalfSinc& half_sinc, double square_threshold)
      : half_sinc_(half_sinc), square_threshold_(square_threshold) {
    series_[0] = half_sinc.s_series();  // highest power first
    for (int k = 1; k < 4; ++k) {
      const std::vector<double>& previous = series_[k - 1];
      const int degree = static_cast<int>(previous.size()) - 1;
      for (int j = 0; j < degree; ++j) series_[k].push_back((degree - j) * previous[j]);
      if (series_[k].empty()) series_[k].push_back(0.0);
    }
  }

  void operator()(double w, double out[4]) const {
    if (w < square_threshold_ * square_threshold_) {
      for (int k = 0; k < 4; ++k) out[k] = horner(series_[k], w);
      return;
    }
    const double t = std::sqrt(w);
    double s, ds, d2s;
    half_sinc_(t, s, ds, d2s);
    const double d3s = half_sinc_.third(t);
    out[0] = s;
    out[1] = ds / (2.0 * t);
    out[2] = (d2s - ds / t) / (4.0 * t * t);
    out[3] = (d3s - 3.0 * d2s / t + 3.0 * ds / (t * t)) / (8.0 * t * t * t);
  }

 private:
  HalfSinc half_sinc_;
  double square_threshold_;
  std::array<std::vector<double>, 4> series_;  // σ and its u-derivatives, highest power first
};

// ξ of one spatial segment (bx, by, e) of rest length L [m] as jets of Order (the table at
// the top of this file; spatial/chain.py's segment_joint_jets).
template <int O>
void spatial_joint_jets(double bx_value, double by_value, double e_value, double length,
                        const HalfAngle& half_angle, std::array<Jet<double, O>, 8>& xi) {
  using J = Jet<double, O>;
  const J bx = J::variable(bx_value, 0), by = J::variable(by_value, 1),
          e = J::variable(e_value, 2);
  J w;  // θ² = bx² + by²
  w.value = bx_value * bx_value + by_value * by_value;
  w.grad = {2.0 * bx_value, 2.0 * by_value, 0.0};
  if constexpr (O >= 2) w.hess[0][0] = w.hess[1][1] = 2.0;
  double f[4];
  half_angle(w.value, f);
  const J sigma = compose(w, f[0], f[1], f[2], f[3]);
  const J quarter_w = scaled(w, 0.25);
  half_angle(quarter_w.value, f);
  const J quarter = compose(quarter_w, f[0], f[1], f[2], f[3]);
  const J kappa = scaled(quarter * quarter, 0.5);
  const J bx_kappa = bx * kappa, by_kappa = by * kappa;
  const J alpha = atan2(bx * sigma, shifted(scaled(bx * bx_kappa, -1.0), 1.0));
  const J beta = asin(scaled(by * bx_kappa, -1.0));
  const J gamma = atan2(scaled(by * sigma, -1.0), shifted(scaled(by * by_kappa, -1.0), 1.0));
  const J half_chord = shifted(e, 1.0) * scaled(sigma, length);
  xi = {alpha, beta, gamma, half_chord, half_chord, alpha, beta, gamma};
}

}  // namespace softmpc::core
