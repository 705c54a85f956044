// exodyn native backend: the second plant family, cylinder_mass (exodyn/cylinder_mass.py
// CylinderMassPlant, docs/native_backend.md): one valve-controlled double-acting cylinder
// (hydraulics.hpp, the stance leg's cylinder and valve, docs/design.md §3 Eq. 1, 12-13)
// pushing a mass m against a spring k and a viscous damper c, horizontal, no gravity, with one
// control period integrated by the plant integrators of integrator.hpp.
//
// State x = [x_p, v, P1, P2]: piston position from mid-stroke (m), velocity (m/s), cap- and
// rod-side pressures (Pa). With x_l = x_p + stroke/2 (from the cap end):
//   dx_p/dt = v
//   m dv/dt = A1 P1 - A2 P2 - k x_p - c v
//   dP1/dt, dP2/dt = Cylinder::pressure_rates(x_l, v, P1, P2, u)
//                  = beta_e/V1 (-A1 v + Q1), beta_e/V2 (A2 v + Q2)
// (Q1, Q2 the flows into chambers 1 and 2, orifice_flows: the sign convention of
// exodyn.hydraulics.Cylinder.pressure_rates).

#pragma once

#include "config.hpp"
#include "hydraulics.hpp"
#include "integrator.hpp"

#include <cmath>
#include <string>

namespace exodyn {

// The cylinder_mass state: 4 entries, fixed capacity (no heap allocation), an empty
// Rk45::scale_floor possible.
using MassState = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1>;

class CylinderMassPlant {
 public:
  // cfg: mass (kg), spring_stiffness (N/m), damping (N s/m), hydraulics (the dict of
  // exodyn.native_config.hydraulics_config, with cap_area and rod_side_area), integrator
  // ("rk45" or "rk4"), substeps (rk4 steps per period), dt (s); optional tolerances and
  // scale_floor (rk45, as the Simulator's; default: sim/loop/integrator.py DEFAULT_TOLERANCES
  // and no floor).
  explicit CylinderMassPlant(const nb::dict &cfg) {
    const std::string w = "";
    const std::string who = "exodyn._native.CylinderMassPlant: ";
    m_ = get_f(cfg, "mass", w);
    k_ = get_f(cfg, "spring_stiffness", w);
    c_ = get_f(cfg, "damping", w);
    if (!(m_ > 0.0 && std::isfinite(m_)) || !(k_ >= 0.0 && std::isfinite(k_)) ||
        !(c_ >= 0.0 && std::isfinite(c_)))
      throw std::invalid_argument(who + "need mass > 0, spring_stiffness >= 0, damping >= 0 "
                                        "(finite), got mass = " + fmt("%g", m_) +
                                  " kg, spring_stiffness = " + fmt("%g", k_) +
                                  " N/m, damping = " + fmt("%g", c_) + " N s/m");
    const nb::dict h = get_d(cfg, "hydraulics", w);
    cyl_.hp = parse_hyd(h, "hydraulics");
    if (cyl_.hp.has_spool() || cyl_.hp.has_friction())
      throw std::invalid_argument(who + "the family models no spool dynamics and no cylinder "
                                        "friction (hydraulics preset 'ideal'); got valve_bandwidth"
                                        " or friction > 0");
    cyl_.name = "cylinder";
    cyl_.A1 = get_f(h, "cap_area", "hydraulics");
    cyl_.A2 = get_f(h, "rod_side_area", "hydraulics");
    cyl_.A1sq = cyl_.A1 * cyl_.A1;
    cyl_.A2sq = cyl_.A2 * cyl_.A2;
    cyl_.ideal_chambers = cyl_.hp.cli == 0.0 && cyl_.hp.eps == 0.0;
    if (!(cyl_.A1 > 0.0) || !(cyl_.A2 > 0.0))
      throw std::invalid_argument(who + "need cap_area > 0 and rod_side_area > 0 (m^2)");
    dt_ = get_f(cfg, "dt", w);
    substeps_ = nb::cast<long>(item(cfg, "substeps", w));
    if (!(dt_ > 0.0) || substeps_ < 1)
      throw std::invalid_argument(who + "need dt > 0 and substeps >= 1");
    use_rk45_ = parse_integrator(cfg, w, 4, rk45_, "CylinderMassPlant", true);
  }

  // d(state)/dt at (t, x, u) (the equations above)
  void evaluate(double /*t*/, const MassState &x, double u, MassState &dx) const {
    dx.resize(4);
    const double x_p = x[0], v = x[1], p1 = x[2], p2 = x[3];
    double dp1, dp2;
    cyl_.pressure_rates(x_p + cyl_.hp.stroke / 2.0, v, p1, p2, u, dp1, dp2);
    const double force = cyl_.A1 * p1 - cyl_.A2 * p2;  // F_L = A1 P1 - A2 P2
    dx[0] = v;
    dx[1] = (force - k_ * x_p - c_ * v) / m_;
    dx[2] = dp1;
    dx[3] = dp2;
  }

  VecX derivatives(double t, const VecX &x, const VecX &u) {
    MassState d;
    evaluate(t, state_arg(x, "derivatives"), command_arg(u, "derivatives"), d);
    ++direct_evaluations_;
    return VecX(d);
  }

  // One control period [t, t + dt] with u held: rk45 (error-controlled, its level kept from
  // one period to the next as sim/loop/integrator.py Rk45) or rk4 with `substeps` steps.
  VecX period(double t, const VecX &x, const VecX &u, double dt) {
    if (!(dt > 0.0))
      throw std::invalid_argument("exodyn._native.CylinderMassPlant.period: need dt > 0");
    MassState xs = state_arg(x, "period");
    const double uu = command_arg(u, "period");
    auto f = [&](double tt, const MassState &xx, MassState &dx) { evaluate(tt, xx, uu, dx); };
    {
      nb::gil_scoped_release release;
      if (use_rk45_)
        rk45_.period(f, t, xs, dt);
      else
        rk4_evaluations_ += rk4_period(f, t, xs, dt, substeps_);
    }
    return VecX(xs);
  }

  // Rewind the integrator: rk45 level 0, counters zeroed.
  void reset() {
    rk45_.reset();
    rk4_evaluations_ = 0;
    direct_evaluations_ = 0;
  }

  // The derivative evaluations of the integrator (period) so far.
  long evaluations() const { return use_rk45_ ? rk45_.stats.evaluations : rk4_evaluations_; }
  nb::dict integrator_stats() const {
    nb::dict d;
    d["evaluations"] = evaluations();
    d["accepted"] = rk45_.stats.accepted;
    d["rejected"] = rk45_.stats.rejected;
    d["forced"] = rk45_.stats.forced;
    d["derivative_calls"] = direct_evaluations_;
    return d;
  }
  std::string integrator() const { return use_rk45_ ? "rk45" : "rk4"; }
  long substeps() const { return substeps_; }
  double dt() const { return dt_; }

 private:
  double m_ = 1.0, k_ = 0.0, c_ = 0.0, dt_ = 1e-3;
  long substeps_ = 1;
  Cylinder cyl_;
  bool use_rk45_ = true;
  Rk45<MassState> rk45_;
  long rk4_evaluations_ = 0, direct_evaluations_ = 0;

  static MassState state_arg(const VecX &x, const char *what) {
    if (x.size() != 4)
      throw std::invalid_argument(std::string("exodyn._native.CylinderMassPlant.") + what +
                                  ": state has " + std::to_string(x.size()) +
                                  " entries, expected 4 [x_p, v, P1, P2]");
    return MassState(x);
  }
  static double command_arg(const VecX &u, const char *what) {
    if (u.size() != 1)
      throw std::invalid_argument(std::string("exodyn._native.CylinderMassPlant.") + what +
                                  ": u has " + std::to_string(u.size()) +
                                  " entries, expected 1 (V)");
    return u[0];
  }
};

}  // namespace exodyn
