// exodyn native backend: a controller set built from its config dict (the "controller" entry of
// sim.backends.native_config, arc.native_controller.controller_config), for the Simulator and
// for the controller set used alone (controller_binding.hpp).

#pragma once

#include "config.hpp"
#include "controller_set.hpp"

#include <memory>
#include <string>

namespace exodyn {

// ControllerSet.signals() as a dict of 1-D arrays (arc/controller_set.py)
inline nb::dict controller_signals_dict(const ControllerSet &cs) {
  nb::dict d;
  cs.visit_signals([&](int s, const auto &v) { d[kCtrlSigNames[s]] = VecX(v); });
  return d;
}

// The per-sample shape of each of ControllerSet.signals(), into d
inline void controller_signal_layout(const ControllerSet &cs, nb::dict &d) {
  cs.visit_signals([&](int s, const auto &v) {
    d[kCtrlSigNames[s]] = nb::make_tuple(static_cast<long>(v.size()));
  });
}

// Fill `cs` from the config dict `c` (arc/controller_set.py ControllerSet: high, observer,
// middle, low) on the nominal leg `leg` (not owned) with sampling time `dt` (s).
inline void parse_controller_set(const nb::dict &c, Leg *leg, double dt, ControllerSet &cs) {
  const std::string w = "controller";
  cs.name = nb::cast<std::string>(item(c, "name", w));
  const std::string middle = nb::cast<std::string>(item(c, "middle", w));
  cs.leg = leg;
  // high level
  const nb::dict h = get_d(c, "high", w);
  cs.high.K1 = get_v(h, "K1", "high", 2);
  cs.high.kf0 = get_v(h, "kf0", "high", 2);
  cs.high.delta_range = get_f(h, "delta_range", "high");
  const VecX cb = get_v(h, "compliance_bounds", "high", 2);
  cs.high.cb_lo = cb[0];
  cs.high.cb_hi = cb[1];
  cs.high.rate = get_v(h, "rate", "high", 4);
  cs.high.dt = dt;
  // observer
  const nb::dict o = get_d(c, "observer", w);
  const MatXR T = get_m(o, "transition", "observer");
  if (T.rows() != 3 || T.cols() != 3)
    throw std::invalid_argument("exodyn._native.Simulator: observer transition must be 3x3");
  cs.observer.transition = T;
  cs.observer.input_gain = get_v(o, "input_gain", "observer", 3);
  cs.observer.slope_gain = get_v(o, "slope_gain", "observer", 3);
  // middle level
  Middle &m = cs.middle;
  m.leg = cs.leg;
  m.dt = dt;
  if (middle == "c1") {
    m.kind = Middle::C1;
    const nb::dict p = get_d(c, "pid", w);
    m.Kp = get_v(p, "Kp", "pid", 2);
    m.Ki = get_v(p, "Ki", "pid", 2);
    m.Kd = get_v(p, "Kd", "pid", 2);
    m.Vf = get_v(p, "Vf", "pid", 2);
    m.theta0 = VecX(0);
    m.theta = VecX(0);
  } else if (middle == "c2" || middle == "c3") {
    m.kind = middle == "c2" ? Middle::C2 : Middle::C3;
    const nb::dict a = get_d(c, "arc", w);
    m.K2 = get_v(a, "K2", "arc", 2);
    m.K3 = get_v(a, "K3", "arc", 2);
    m.proj = parse_proj(a, "arc", 9);
    m.theta0 = get_v(a, "theta0", "arc", 9);
    m.theta = m.theta0;
    m.regressor = std::make_unique<Regressor>(cs.leg);
  } else {
    throw std::invalid_argument("exodyn._native.Simulator: unknown middle level '" + middle + "'");
  }
  // low level
  const nb::dict l = get_d(c, "low", w);
  cs.low.hp = parse_hyd(get_d(l, "hydraulics", "low"), "low.hydraulics");
  cs.low.cyl = parse_cylinders(nb::cast<nb::list>(item(l, "cylinders", "low")), cs.low.hp,
                               "low.cylinders");
  cs.low.K4 = get_v(l, "K4", "low", 2);
  cs.low.proj = parse_proj(l, "low", 4);
  cs.low.alpha = get_f(l, "alpha", "low");
  cs.low.beta_min = get_f(l, "beta_min", "low");
  cs.low.dt = dt;
  cs.low.theta = Vec4(cs.low.hp.be, cs.low.hp.be, 0.0, 0.0);
}

}  // namespace exodyn
