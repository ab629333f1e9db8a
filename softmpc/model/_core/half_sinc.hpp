// s(q) = sin(q/2)/q and its derivatives (softmpc.model.half_sinc is the one home of the
// series: the core is handed its coefficients and threshold, so both backends evaluate the
// same polynomials below the threshold and the same closed forms above it).
#pragma once

#include <cmath>
#include <utility>
#include <vector>

namespace softmpc::core {

inline double horner(const std::vector<double>& coefficients, double u) {
  double result = coefficients.front();
  for (std::size_t i = 1; i < coefficients.size(); ++i) result = result * u + coefficients[i];
  return result;
}

class HalfSinc {
 public:
  // The Horner coefficients (highest power of u = q² first) of s, s'/q and s'', and the
  // |q| below which they are used (softmpc.model.half_sinc.series_coefficients).
  HalfSinc(std::vector<double> s_series, std::vector<double> ds_series,
           std::vector<double> d2s_series, double threshold)
      : s_series_(std::move(s_series)),
        ds_series_(std::move(ds_series)),
        d2s_series_(std::move(d2s_series)),
        threshold_(threshold) {
    // d³s/dq³ = 2q P'(q²) below the threshold, P the polynomial of the d²s/dq² series
    // (highest power first), differentiated as softmpc.model.half_sinc does.
    const int degree = static_cast<int>(d2s_series_.size()) - 1;
    for (int k = 0; k < degree; ++k) d3s_series_.push_back(2.0 * (degree - k) * d2s_series_[k]);
  }

  // s(q) and its first two derivatives (softmpc.model.half_sinc.half_sinc).
  void operator()(double q, double& s, double& ds, double& d2s) const {
    if (-threshold_ < q && q < threshold_) {
      const double u = q * q;
      s = horner(s_series_, u);
      ds = q * horner(ds_series_, u);
      d2s = horner(d2s_series_, u);
      return;
    }
    const double sn = std::sin(0.5 * q), cs = std::cos(0.5 * q);
    s = sn / q;
    ds = cs / (2.0 * q) - sn / (q * q);
    d2s = -sn / (4.0 * q) - cs / (q * q) + 2.0 * sn / (q * q * q);
  }

  // The Horner coefficients of s (highest power of u = q² first).
  const std::vector<double>& s_series() const { return s_series_; }

  // d³s/dq³ (softmpc.model.half_sinc.half_sinc_third).
  double third(double q) const {
    if (-threshold_ < q && q < threshold_) return q * horner(d3s_series_, q * q);
    const double sn = std::sin(0.5 * q), cs = std::cos(0.5 * q), q2 = q * q;
    return -cs / (8.0 * q) + 0.75 * sn / q2 + 3.0 * cs / (q2 * q) - 6.0 * sn / (q2 * q2);
  }

 private:
  std::vector<double> s_series_, ds_series_, d2s_series_, d3s_series_;
  double threshold_;
};

}  // namespace softmpc::core
