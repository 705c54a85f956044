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
};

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
    const double be = hp.be;
    dp1 = be / v1 * (-A1 * dx_l + q1);
    dp2 = be / v2 * (A2 * dx_l + q2);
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
