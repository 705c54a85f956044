// exodyn native backend: valve orifices and cylinders (exodyn/hydraulics.py).

#pragma once

#include "types.hpp"

#include <cmath>
#include <string>

namespace exodyn {

// ---------------------------------------------------------------------------------------------
// Hydraulics (exodyn/hydraulics.py)
// ---------------------------------------------------------------------------------------------
struct HydParams {
  double ps = 0, pr = 0, be = 0, stroke = 0, vdead = 0, kq = 0, dp0 = 0, valve_limit = 0;
  // docs/design.md §7, zero = off: spool omega_v, zeta_v; friction F_c, F_s, v_s, v_t, b_v;
  // internal leakage C_li; entrained air epsilon
  double wv = 0, zv = 0, Fc = 0, Fs = 0, vs = 0, vt = 0, bv = 0, cli = 0, eps = 0;
  bool has_spool() const { return wv > 0.0; }           // HydraulicParams.has_spool
  bool has_friction() const { return Fs > 0.0 || bv > 0.0; }  // .has_friction
};

constexpr double kAirP0 = 1.0e5;  // AIR_REFERENCE_PRESSURE, Pa
constexpr double kAirN = 1.4;     // AIR_POLYTROPIC_INDEX

// effective_bulk_modulus: beta(P) = beta_e / (1 + eps (p0/P)^(1/n) (beta_e/(n P) - 1)), 0 for
// P <= 0 (docs/design.md §7)
inline double effective_bulk_modulus(double p, const HydParams &hp) {
  if (hp.eps == 0.0) return hp.be;
  if (p <= 0.0) return 0.0;
  const double n = kAirN;
  return hp.be / (1.0 + hp.eps * std::pow(kAirP0 / p, 1.0 / n) * (hp.be / (n * p) - 1.0));
}

// friction_force: F_f(v) = [F_c + (F_s - F_c) exp(-(v/v_s)^2)] tanh(v/v_t) + b_v v (§7)
inline double friction_force(double v, const HydParams &p) {
  double f = 0.0;
  if (p.Fs > 0.0) {
    double level = p.Fc;
    if (p.Fs > p.Fc) {
      const double r = v / p.vs;
      level = p.Fc + (p.Fs - p.Fc) * std::exp(-(r * r));
    }
    f = level * std::tanh(v / p.vt);
  }
  return f + p.bv * v;
}

// _sroot
inline double sroot(double dp, double dp0) {
  if (dp >= dp0) return std::sqrt(dp);
  if (dp <= -dp0) return -std::sqrt(-dp);
  return dp / std::sqrt(dp0);
}

// orifice_flows
inline void orifice_flows(double u, double p1, double p2, const HydParams &p, double &q1,
                          double &q2) {
  if (u >= 0.0) {
    q1 = p.kq * u * sroot(p.ps - p1, p.dp0);
    q2 = -p.kq * u * sroot(p2 - p.pr, p.dp0);
  } else {
    q1 = p.kq * u * sroot(p1 - p.pr, p.dp0);
    q2 = -p.kq * u * sroot(p.ps - p2, p.dp0);
  }
}

// Cylinder; the derived constants (A1, A2, A1², A2², ab, a²+b², l_retracted) come from the
// Python object so that they are bit-identical.
struct Cylinder {
  std::string name;
  double A1 = 0, A2 = 0, A1sq = 0, A2sq = 0, ab = 0, a2b2 = 0, phi0 = 0, l_ret = 0;
  HydParams hp;
  bool ideal_chambers = true;  // no leakage, no air: the ideal plant's operation order

  double length(double q) const { return std::sqrt(a2b2 - 2.0 * ab * std::cos(q + phi0)); }
  double moment_arm(double q) const { return moment_arm(q, length(q)); }
  // with length(q) already at hand (the same value: bit-identical)
  double moment_arm(double q, double len) const { return ab * std::sin(q + phi0) / len; }
  double piston_position(double q) const { return length(q) - l_ret; }
  void volumes(double x_l, double &v1, double &v2) const {
    v1 = hp.vdead + A1 * x_l;
    v2 = hp.vdead + A2 * (hp.stroke - x_l);
  }
  void pressure_rates(double x_l, double dx_l, double p1, double p2, double u, double &dp1,
                      double &dp2) const {
    double v1, v2, q1, q2;
    volumes(x_l, v1, v2);
    orifice_flows(u, p1, p2, hp, q1, q2);
    if (ideal_chambers) {
      const double be = hp.be;
      dp1 = be / v1 * (-A1 * dx_l + q1);
      dp2 = be / v2 * (A2 * dx_l + q2);
      return;
    }
    // leakage Q_li = C_li (P1 - P2) and beta(P) (docs/design.md §7)
    const double b1 = effective_bulk_modulus(p1, hp), b2 = effective_bulk_modulus(p2, hp);
    const double q_li = hp.cli * (p1 - p2);
    dp1 = b1 / v1 * (-A1 * dx_l + q1 - q_li);
    dp2 = b2 / v2 * (A2 * dx_l + q2 + q_li);
  }
  double load_flow_gain(double x_l, double p1, double p2, double sign) const {
    double v1, v2;
    volumes(x_l, v1, v2);
    const double dp0 = hp.dp0;
    double s1, s2;
    if (sign >= 0.0) {
      s1 = sroot(hp.ps - p1, dp0);
      s2 = sroot(p2 - hp.pr, dp0);
    } else {
      s1 = sroot(p1 - hp.pr, dp0);
      s2 = sroot(hp.ps - p2, dp0);
    }
    return hp.kq * (A1 / v1 * s1 + A2 / v2 * s2);
  }
  double velocity_coefficient(double x_l) const {
    double v1, v2;
    volumes(x_l, v1, v2);
    return A1sq / v1 + A2sq / v2;
  }
};

}  // namespace exodyn
