// The actuators the period integrators can drive (softmpc/model/actuators/: the Python
// classes are the reference, tests/test_actuated_core.py compares the two): the pressure
// lag, the ideal pressure source, the valve-fed chamber and tendons, the same formulas.
#pragma once

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common.hpp"

namespace softmpc::core {

// An actuator of n segments: its state z (the plant's x = (q, q̇, z), plant.hpp) and the
// torque on the segments' coordinates. Its parameters, one per chamber (or per segment), come
// from the Python actuator's core_parameters() through softmpc.model.plant.Plant.
enum class ActuatorKind { kPressureLag, kPressureSource, kValveChamber, kTendons };

class ActuatorModel {
 public:
  // kind: "pressure_lag" (gain, gain_q per segment; p_min, p_max, tau_up, tau_down per
  // chamber, n or 2n of them: one-sided or antagonistic), "pressure_source" (the same
  // without a lag: the chambers' pressure is the clipped command, no state); either of them
  // with a seventh array, the chamber map G (n x k, row-major) of chambers at angles around
  // spatial segments (pressure_lag.py, eqs. (S14)-(S15)): then τ = G p, gain and gain_q are
  // empty and the k chambers' limits and lags follow; or
  // "valve_chamber" (gain, flow_scale, critical_ratio, supply, volume, volume_slope,
  // polytropic_index, gas_rt, atmosphere, each per segment; see valve_chamber.py), or the
  // same around spatial segments: gain empty, the other eight per chamber (m of them), then
  // the chamber map G and the chamber directions S (n x m each, row-major): τ = G (p − p_atm)
  // and chamber i's bending coordinate s_i = S[:, i] · q (its volume V₀ + V_q s_i); or
  // "tendons" (tendons.py, eqs. (T1)-(T3)): the moment arms G (n x m, row-major), whether
  // tendon j runs through segment i (m x segments, row-major, 0 or 1), each segment's
  // number of coordinates (1 planar: its wrap |q|; 2 or 3 spatial: |b|), μ and
  // tension_max per tendon, and (tau, slip_length).
  ActuatorModel(const std::string& kind, int n, const std::vector<Vector>& parameters) : n_(n) {
    if (n < 1) throw std::invalid_argument("n must be >= 1, got " + std::to_string(n));
    if (kind == "tendons") {
      init_tendons(parameters);
      return;
    }
    std::size_t expected = 0;
    if (kind == "pressure_lag" || kind == "pressure_source") {
      kind_ = kind == "pressure_lag" ? ActuatorKind::kPressureLag : ActuatorKind::kPressureSource;
      expected = 6;
    } else if (kind == "valve_chamber") {
      kind_ = ActuatorKind::kValveChamber;
      expected = 9;
    } else {
      throw std::invalid_argument(
          "actuator kind must be pressure_lag, pressure_source, valve_chamber or tendons, got " +
          kind);
    }
    const bool valve = kind_ == ActuatorKind::kValveChamber;
    const std::size_t mapped_arrays = expected + (valve ? 2 : 1);
    mapped_ = parameters.size() == mapped_arrays;
    if (parameters.size() != expected && !mapped_)
      throw std::invalid_argument(kind + " takes " + std::to_string(expected) + " or " +
                                  std::to_string(mapped_arrays) + " parameter arrays, got " +
                                  std::to_string(parameters.size()));
    params_ = parameters;
    inputs_ = n;
    if (valve && mapped_) {
      inputs_ = static_cast<int>(params_[1].size());
      check_map(kind, expected);
    } else if (!valve) {
      inputs_ = static_cast<int>(params_[2].size());
      if (mapped_) {
        check_map(kind, expected);
      } else if (inputs_ != n && inputs_ != 2 * n)
        throw std::invalid_argument("p_min must have n or 2n entries (one per chamber), got " +
                                    std::to_string(inputs_));
    }
    for (std::size_t i = 0; i < expected; ++i) {
      const auto size = static_cast<int>(params_[i].size());
      const bool gains = valve ? i == 0 : i < 2;  // empty with a chamber map
      const int want = gains ? (mapped_ ? 0 : n) : (valve && !mapped_ ? n : inputs_);
      if (size != want)
        throw std::invalid_argument(kind + " parameter " + std::to_string(i) + " must have " +
                                    std::to_string(want) + " entries, got " +
                                    std::to_string(size));
    }
    states_ = kind_ == ActuatorKind::kPressureSource ? 0 : inputs_;
    pressure_.setZero(inputs_);
  }

  int n() const { return n_; }
  int n_states() const { return states_; }
  int n_inputs() const { return inputs_; }

  // τ(q, z, u) [N·m] into tau (n entries).
  void torque(const double* q, const double* z, const double* u, double* tau) {
    if (kind_ == ActuatorKind::kTendons) {
      tendon_torque(q, z, u, tau, nullptr, nullptr);
      return;
    }
    const Vector &g = params_[0], &g_q = params_[1];
    const double* p = z;  // the chambers' (gauge) pressures: z, or p_cmd without a lag
    if (kind_ == ActuatorKind::kPressureSource) {
      command(u, pressure_.data());
      p = pressure_.data();
    }
    if (mapped_) {  // τ = G p
      Eigen::Map<Vector>(tau, n_).noalias() = map_ * Eigen::Map<const Vector>(p, inputs_);
      return;
    }
    if (kind_ == ActuatorKind::kValveChamber) {  // τ = g · (p − p_atm)
      for (int i = 0; i < n_; ++i) tau[i] = g[i] * z[i];
      return;
    }
    for (int i = 0; i < n_; ++i) {
      const double gain = g[i] + g_q[i] * q[i];
      tau[i] = inputs_ == n_ ? gain * p[i] : gain * (p[i] - p[n_ + i]);
    }
  }

  // ż(q, q̇, z, u) into dz (n_states() entries).
  void state_derivative(const double* q, const double* dq, const double* z, const double* u,
                        double* dz) {
    if (kind_ == ActuatorKind::kPressureSource) return;
    if (kind_ == ActuatorKind::kTendons) {
      const int m = inputs_, lag = tendon_lag_ ? m : 0;
      const Vector& t_max = params_[4];
      for (int j = 0; j < lag; ++j)
        dz[j] = (std::clamp(u[j], 0.0, t_max[j]) - z[j]) / params_[5][0];
      if (!tendon_friction_) return;
      for (int j = 0; j < m; ++j) {
        const double v = map_.col(j).dot(Eigen::Map<const Vector>(dq, n_));
        dz[lag + j] = params_[3][j] > 0.0 ? (v - std::abs(v) * z[lag + j]) / params_[5][1] : 0.0;
      }
      return;
    }
    if (kind_ == ActuatorKind::kPressureLag) {  // ṗ = (p_cmd − p) / T, T_up or T_down
      const Vector &tau_up = params_[4], &tau_down = params_[5];
      command(u, pressure_.data());
      for (int i = 0; i < inputs_; ++i) {
        const double error = pressure_[i] - z[i];
        dz[i] = error / (error > 0.0 ? tau_up[i] : tau_down[i]);
      }
      return;
    }
    // ISO 6358 flow into a polytropic chamber: ṗ = (n / V) (R T ṁ − p V̇).
    const Vector &supply = params_[3], &volume = params_[4], &slope = params_[5],
                 &index = params_[6], &gas_rt = params_[7], &atmosphere = params_[8];
    for (int i = 0; i < states_; ++i) {
      const double p = z[i] + atmosphere[i];
      double flow, unused;
      unit_flow(i, p, u[i] > 0.0 ? supply[i] : atmosphere[i], flow, unused);
      const double mass_flow = std::abs(u[i]) * flow;
      const double dV = slope[i] * chamber_coordinate(dq, i);
      const double rt_mdot = gas_rt[i] * mass_flow;
      dz[i] = index[i] / (volume[i] + slope[i] * chamber_coordinate(q, i)) * (rt_mdot - p * dV);
    }
  }

  // The partial derivatives of torque() and state_derivative() at (q, q̇, z, u): ∂τ/∂q
  // (n x n; diagonal but for tendons with friction, 0 with a chamber map or a valve), ∂τ/∂z (n x n_states), ∂τ/∂u (n x
  // n_inputs), ∂ż/∂q and ∂ż/∂q̇ (n_states x n; 0 but for the valve-fed chamber, whose volume
  // follows its bending), ∂ż/∂z (diagonal, n_states) and ∂ż/∂u (n_states x n_inputs). At a
  // kink the derivative from inside the command's range (a command at p_min or p_max
  // passes) and, for the lag's error at 0, T_down's (the branch state_derivative() takes
  // there); the valve's as valve_chamber.py's jacobians() (at u = 0 the mean of the two
  // sides' slopes).
  void jacobians(const double* q, const double* dq, const double* z, const double* u,
                 Matrix& dtau_dq, Matrix& dtau_dz, Matrix& dtau_du, Matrix& dz_dq,
                 Matrix& dz_ddq, Vector& dz_dz, Matrix& dz_du) {
    const Vector &g = params_[0], &g_q = params_[1], &p_min = params_[2], &p_max = params_[3];
    dtau_dq.setZero(n_, n_);
    dtau_dz.setZero(n_, states_);
    dtau_du.setZero(n_, inputs_);
    dz_dq.setZero(states_, n_);
    dz_ddq.setZero(states_, n_);
    dz_dz.setZero(states_);
    dz_du.setZero(states_, inputs_);
    if (kind_ == ActuatorKind::kValveChamber) {
      valve_jacobians(q, dq, z, u, dtau_dz, dz_dq, dz_ddq, dz_dz, dz_du);
      return;
    }
    if (kind_ == ActuatorKind::kTendons) {
      tendon_jacobians(q, dq, z, u, dtau_dq, dtau_dz, dtau_du, dz_ddq, dz_dz, dz_du);
      return;
    }
    command(u, pressure_.data());
    const double* p = kind_ == ActuatorKind::kPressureSource ? pressure_.data() : z;
    Matrix& pressures = kind_ == ActuatorKind::kPressureSource ? dtau_du : dtau_dz;
    if (mapped_) pressures = map_;
    for (int i = 0; i < n_ && !mapped_; ++i) {
      const double gain = g[i] + g_q[i] * q[i];
      const bool antagonistic = inputs_ != n_;
      dtau_dq(i, i) = g_q[i] * (antagonistic ? p[i] - p[n_ + i] : p[i]);
      pressures(i, i) = gain;
      if (antagonistic) pressures(i, n_ + i) = -gain;
    }
    for (int c = 0; c < inputs_; ++c) {
      const double passes = u[c] >= p_min[c] && u[c] <= p_max[c] ? 1.0 : 0.0;
      if (kind_ == ActuatorKind::kPressureSource) {
        dtau_du.col(c) *= passes;
        continue;
      }
      const double error = pressure_[c] - z[c];
      const double rate = 1.0 / (error > 0.0 ? params_[4][c] : params_[5][c]);
      dz_dz[c] = -rate;
      dz_du(c, c) = passes * rate;
    }
  }

 private:
  // Tendons (tendons.py): the parameters checked, G in map_, the wraps' rows.
  void init_tendons(const std::vector<Vector>& parameters) {
    kind_ = ActuatorKind::kTendons;
    if (parameters.size() != 6)
      throw std::invalid_argument("tendons take 6 parameter arrays, got " +
                                  std::to_string(parameters.size()));
    params_ = parameters;
    const int m = static_cast<int>(params_[3].size());
    const int segments = static_cast<int>(params_[2].size());
    if (m < 1 || params_[4].size() != m || params_[5].size() != 2)
      throw std::invalid_argument("tendons: mu and tension_max need one entry per tendon, and "
                                  "(tau, slip_length) two");
    if (params_[0].size() != static_cast<Eigen::Index>(n_) * m || !params_[0].allFinite())
      throw std::invalid_argument("tendons: the moment arms must have n x m finite entries");
    if (params_[1].size() != static_cast<Eigen::Index>(m) * segments)
      throw std::invalid_argument("tendons: the routing must have m x segments entries");
    int rows = 0;
    for (int i = 0; i < segments; ++i) {
      const int c = static_cast<int>(params_[2][i]);
      if (c < 1 || c > 3) throw std::invalid_argument("tendons: a segment has 1 to 3 coordinates");
      segment_start_.push_back(rows);
      rows += c;
    }
    if (rows != n_) throw std::invalid_argument("tendons: the segments' coordinates must sum to n");
    segment_start_.push_back(rows);
    map_ = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
        params_[0].data(), n_, m);
    inputs_ = m;
    tendon_lag_ = params_[5][0] > 0.0;
    tendon_friction_ = (params_[3].array() > 0.0).any();
    states_ = m * (static_cast<int>(tendon_lag_) + static_cast<int>(tendon_friction_));
    pressure_.setZero(m);
    mean_.setZero(m, segments);
    slope_.setZero(m, segments);
    wrap_.setZero(segments);
  }

  // The wraps θ_i (|q_i| planar, |b_i| spatial) into wrap_.
  void tendon_wraps(const double* q) {
    const auto segments = static_cast<int>(wrap_.size());
    for (int i = 0; i < segments; ++i) {
      const int r = segment_start_[i];
      wrap_[i] = segment_start_[i + 1] - r == 1 ? std::abs(q[r]) : std::hypot(q[r], q[r + 1]);
    }
  }

  // τ (T3) into tau; with dtau_dq and dtau_dsigma (not null) also their derivatives
  // (n x n, n x m). The tensions T into pressure_.
  void tendon_torque(const double* q, const double* z, const double* u, double* tau,
                     Matrix* dtau_dq, Matrix* dtau_dsigma) {
    const int m = inputs_, lag = tendon_lag_ ? m : 0;
    const auto segments = static_cast<int>(wrap_.size());
    for (int j = 0; j < m; ++j) pressure_[j] = lag ? z[j] : std::clamp(u[j], 0.0, params_[4][j]);
    Eigen::Map<Vector> out(tau, n_);
    if (!tendon_friction_) {
      out.noalias() = map_ * pressure_;
      return;
    }
    tendon_wraps(q);
    out.setZero();
    for (int j = 0; j < m; ++j) {
      const double sigma = std::clamp(z[lag + j], -1.0, 1.0);
      const double a = params_[3][j] * sigma;
      double before = 0.0;
      for (int i = 0; i < segments; ++i) {
        if (params_[1][j * segments + i] == 0.0) {
          mean_(j, i) = slope_(j, i) = 0.0;
          continue;
        }
        const double x = a * wrap_[i], lead = std::exp(-a * before);
        mean_(j, i) = lead * mean_factor(x);
        slope_(j, i) = lead * mean_factor_slope(x);
        for (int r = segment_start_[i]; r < segment_start_[i + 1]; ++r)
          out[r] += map_(r, j) * mean_(j, i) * pressure_[j];
        if (dtau_dsigma != nullptr && std::abs(z[lag + j]) <= 1.0) {
          const double dc_da = -before * mean_(j, i) + wrap_[i] * slope_(j, i);
          for (int r = segment_start_[i]; r < segment_start_[i + 1]; ++r)
            (*dtau_dsigma)(r, j) = map_(r, j) * dc_da * params_[3][j] * pressure_[j];
        }
        if (dtau_dq != nullptr) {
          // ∂c_ji/∂θ_k: −a c_ji for k < i, a e^(−a B_i) φ'(a θ_i) for k = i; times ∂θ_k/∂q
          for (int k = 0; k <= i; ++k) {
            const double dc = k == i ? a * slope_(j, i) : -a * mean_(j, i);
            const int s = segment_start_[k];
            double weight = 0.0;
            for (int r = segment_start_[i]; r < segment_start_[i + 1]; ++r) {
              weight = map_(r, j) * dc * pressure_[j];
              if (segment_start_[k + 1] - s == 1) {
                (*dtau_dq)(r, s) += weight * static_cast<double>((q[s] > 0.0) - (q[s] < 0.0));
              } else if (wrap_[k] > 0.0) {
                (*dtau_dq)(r, s) += weight * q[s] / wrap_[k];
                (*dtau_dq)(r, s + 1) += weight * q[s + 1] / wrap_[k];
              }
            }
          }
        }
        before += wrap_[i];
      }
    }
  }

  void tendon_jacobians(const double* q, const double* dq, const double* z, const double* u,
                        Matrix& dtau_dq, Matrix& dtau_dz, Matrix& dtau_du, Matrix& dz_ddq,
                        Vector& dz_dz, Matrix& dz_du) {
    const int m = inputs_, lag = tendon_lag_ ? m : 0;
    const auto segments = static_cast<int>(wrap_.size());
    sigma_jacobian_.setZero(n_, m);
    tendon_torque(q, z, u, scratch_tau(), &dtau_dq, &sigma_jacobian_);
    // ∂τ/∂T: G with each segment's mean factor
    tension_map_ = map_;
    if (tendon_friction_) {
      for (int j = 0; j < m; ++j)
        for (int i = 0; i < segments; ++i)
          for (int r = segment_start_[i]; r < segment_start_[i + 1]; ++r)
            tension_map_(r, j) = map_(r, j) * mean_(j, i);
    }
    for (int j = 0; j < m; ++j) {
      const double passes = u[j] >= 0.0 && u[j] <= params_[4][j] ? 1.0 : 0.0;  // closed range
      if (lag) {
        dtau_dz.col(j) = tension_map_.col(j);
        dz_dz[j] = -1.0 / params_[5][0];
        dz_du(j, j) = passes / params_[5][0];
      } else {
        dtau_du.col(j) = tension_map_.col(j) * passes;
      }
    }
    if (!tendon_friction_) return;
    dtau_dz.rightCols(m) = sigma_jacobian_;
    for (int j = 0; j < m; ++j) {
      if (params_[3][j] <= 0.0) continue;
      const double v = map_.col(j).dot(Eigen::Map<const Vector>(dq, n_));
      const double sigma = z[lag + j];
      const double sign = static_cast<double>((v > 0.0) - (v < 0.0));
      dz_ddq.row(lag + j) = (1.0 - sign * sigma) / params_[5][1] * map_.col(j).transpose();
      dz_dz[lag + j] = -std::abs(v) / params_[5][1];
    }
  }

  double* scratch_tau() {
    scratch_.resize(n_);
    return scratch_.data();
  }

  // (1 − e^(−x)) / x and its slope (e^(−x) (1 + x) − 1) / x², by their series near 0.
  static double mean_factor(double x) {
    if (std::abs(x) < 1e-6) return 1.0 - 0.5 * x + x * x / 6.0;
    return -std::expm1(-x) / x;
  }
  static double mean_factor_slope(double x) {
    if (std::abs(x) < 1e-4) return -0.5 + x / 3.0 - x * x / 8.0;
    return (std::exp(-x) * (1.0 + x) - 1.0) / (x * x);
  }

  // The valve-fed chambers' part of jacobians(): ∂τ/∂z = G (or diag g), and each chamber's
  // ṗ = (n / V) (R T ṁ − p V_q ṡ) differentiated through V = V₀ + V_q s and ṁ.
  void valve_jacobians(const double* q, const double* dq, const double* z, const double* u,
                       Matrix& dtau_dz, Matrix& dz_dq, Matrix& dz_ddq, Vector& dz_dz,
                       Matrix& dz_du) const {
    const Vector &g = params_[0], &supply = params_[3], &volume = params_[4],
                 &slope = params_[5], &index = params_[6], &gas_rt = params_[7],
                 &atmosphere = params_[8];
    if (mapped_) dtau_dz = map_;
    for (int i = 0; i < states_; ++i) {
      if (!mapped_) dtau_dz(i, i) = g[i];
      const double p = z[i] + atmosphere[i];
      double fill, dfill, vent, dvent;
      unit_flow(i, p, supply[i], fill, dfill);
      unit_flow(i, p, atmosphere[i], vent, dvent);
      const double opening = std::abs(u[i]);
      const double mdot = opening * (u[i] > 0.0 ? fill : vent);
      const double dmdot_dz = opening * (u[i] > 0.0 ? dfill : dvent);
      const double dmdot_du = u[i] > 0.0 ? fill : (u[i] < 0.0 ? -vent : 0.5 * (fill - vent));
      const double v = volume[i] + slope[i] * chamber_coordinate(q, i);
      const double ds = chamber_coordinate(dq, i);
      const double rate = gas_rt[i] * mdot - p * slope[i] * ds;
      const double dzdot_ds = -index[i] * slope[i] * rate / (v * v);
      const double dzdot_dds = -index[i] / v * p * slope[i];
      if (mapped_) {  // ∂s_i/∂q = S[:, i]ᵀ
        dz_dq.row(i) = dzdot_ds * directions_.col(i).transpose();
        dz_ddq.row(i) = dzdot_dds * directions_.col(i).transpose();
      } else {
        dz_dq(i, i) = dzdot_ds;
        dz_ddq(i, i) = dzdot_dds;
      }
      dz_dz[i] = index[i] / v * (gas_rt[i] * dmdot_dz - slope[i] * ds);
      dz_du(i, i) = index[i] / v * gas_rt[i] * dmdot_du;
    }
  }

  // Chamber i's mass flow at a full opening [kg/s] between the chamber (absolute p [Pa])
  // and the side `other` [Pa] it is open to (ISO 6358, valve_chamber.py's _unit_flow), and
  // its derivative by p [kg/(s·Pa)]: ∂φ/∂r = −x / (φ (1 − b)) inside the subsonic range, 0
  // where choked (x = 0) and where p = other (x = 1, the slope infinite).
  void unit_flow(int i, double p, double other, double& flow, double& dflow) const {
    const double ratio = params_[2][i];
    const double upstream = std::max(other, p), downstream = std::min(other, p);
    const double r = downstream / upstream;
    const double x_raw = (r - ratio) / (1.0 - ratio);
    const double x = std::clamp(x_raw, 0.0, 1.0);
    const double phi = std::sqrt(1.0 - x * x);
    const double d_up = p > other ? 1.0 : 0.0;
    const double dr_dp = ((1.0 - d_up) * upstream - downstream * d_up) / (upstream * upstream);
    const bool inside = x_raw > 0.0 && x_raw < 1.0;
    const double dphi_dp = inside ? -x / phi * dr_dp / (1.0 - ratio) : 0.0;
    const double scale = static_cast<double>((other > p) - (other < p)) * params_[1][i];
    flow = scale * upstream * phi;
    dflow = scale * (d_up * phi + upstream * dphi_dp);
  }

  // Chamber i's bending coordinate of x (q or q̇): S[:, i] · x with a chamber map, else x_i.
  double chamber_coordinate(const double* x, int i) const {
    if (!mapped_) return x[i];
    return directions_.col(i).dot(Eigen::Map<const Vector>(x, n_));
  }

  // The chamber map G from the array after the per-chamber ones (`first`), and for the
  // valve-fed chambers the directions S from the next: n x k entries each, row-major, finite.
  void check_map(const std::string& kind, std::size_t first) {
    const bool valve = kind_ == ActuatorKind::kValveChamber;
    for (std::size_t a = first; a < first + (valve ? 2 : 1); ++a) {
      const std::string what = a == first ? " chamber map" : " chamber directions";
      const Vector& flat = params_[a];
      if (inputs_ < 1 || flat.size() != static_cast<Eigen::Index>(n_) * inputs_)
        throw std::invalid_argument(kind + what + " must have n x k = " + std::to_string(n_) +
                                    " x " + std::to_string(inputs_) + " entries, got " +
                                    std::to_string(flat.size()));
      if (!flat.allFinite()) throw std::invalid_argument(kind + what + " must be finite");
      (a == first ? map_ : directions_) =
          Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                         Eigen::RowMajor>>(flat.data(), n_, inputs_);
    }
  }

  // p_cmd = clip(u, p_min, p_max) [Pa] per chamber.
  void command(const double* u, double* out) const {
    const Vector &p_min = params_[2], &p_max = params_[3];
    for (int i = 0; i < inputs_; ++i) out[i] = std::min(std::max(u[i], p_min[i]), p_max[i]);
  }

  ActuatorKind kind_;
  bool mapped_ = false;  // the torque through the chamber map G (map_)
  bool tendon_lag_ = false, tendon_friction_ = false;
  std::vector<int> segment_start_;  // tendons: each segment's first coordinate, then n
  Matrix mean_, slope_, tension_map_, sigma_jacobian_;  // tendons: per (tendon, segment)
  Vector wrap_, scratch_;
  Matrix map_, directions_;  // G, and S of valve-fed chambers (chamber_coordinate())
  int n_, inputs_, states_;
  std::vector<Vector> params_;
  Vector pressure_;
};

}  // namespace softmpc::core
