// exodyn native backend: reading the walking family's config dicts (the plant's,
// exodyn.walking.native.native_config, and the compiled walking controllers'): shared by the
// translation units walking_bindings.cpp and walking_arc_bindings.cpp.

#pragma once

#include "hydraulics.hpp"
#include "low_level.hpp"
#include "types.hpp"
#include "walking_model.hpp"

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/string.h>

#include <stdexcept>
#include <string>

namespace exodyn {

namespace nb = nanobind;

inline const std::string kWho = "exodyn._native.WalkingPlant: ";

inline nb::object witem(const nb::dict &d, const char *key, const std::string &where) {
  if (!d.contains(key))
    throw std::invalid_argument(kWho + "config " + where + " has no key '" + key + "'");
  return d[key];
}
inline double wget_f(const nb::dict &d, const char *key, const std::string &where) {
  return nb::cast<double>(witem(d, key, where));
}
inline VecX wget_v(const nb::dict &d, const char *key, const std::string &where, long n) {
  VecX v = nb::cast<VecX>(witem(d, key, where));
  if (v.size() != n)
    throw std::invalid_argument(kWho + "config " + where + "['" + key + "'] has size " +
                                std::to_string(v.size()) + ", expected " + std::to_string(n));
  return v;
}

inline HydParams parse_hydraulics(const nb::dict &d) {
  const std::string w = "['hydraulics']";
  HydParams p;
  p.ps = wget_f(d, "supply_pressure", w);
  p.pr = wget_f(d, "tank_pressure", w);
  p.be = wget_f(d, "bulk_modulus", w);
  p.stroke = wget_f(d, "stroke", w);
  p.vdead = wget_f(d, "dead_volume", w);
  p.kq = wget_f(d, "flow_gain", w);
  p.dp0 = wget_f(d, "laminar_pressure_drop", w);
  p.valve_limit = wget_f(d, "valve_limit", w);
  p.wv = wget_f(d, "valve_bandwidth", w);
  p.zv = wget_f(d, "valve_damping", w);
  p.Fc = wget_f(d, "coulomb_friction", w);
  p.Fs = wget_f(d, "static_friction", w);
  p.vs = wget_f(d, "stribeck_velocity", w);
  p.vt = wget_f(d, "friction_smoothing_velocity", w);
  p.bv = wget_f(d, "viscous_friction", w);
  p.cli = wget_f(d, "internal_leakage", w);
  p.eps = wget_f(d, "air_fraction", w);
  return p;
}

// exodyn.native_config.cylinder_config's dict, on the hydraulics hp
inline void parse_cylinder(const nb::dict &d, const HydParams &hp, const std::string &w,
                           Cylinder &cy) {
  cy.name = nb::cast<std::string>(witem(d, "name", w));
  cy.A1 = wget_f(d, "A1", w);
  cy.A2 = wget_f(d, "A2", w);
  cy.A1sq = wget_f(d, "A1sq", w);
  cy.A2sq = wget_f(d, "A2sq", w);
  cy.ab = wget_f(d, "ab", w);
  cy.a2b2 = wget_f(d, "a2b2", w);
  cy.phi0 = wget_f(d, "phi0", w);
  cy.l_ret = wget_f(d, "l_retracted", w);
  cy.hp = hp;
  cy.ideal_chambers = hp.cli == 0.0 && hp.eps == 0.0;
}

// A walking controller's L1 (one leg's arc.low_level.ForceTrackingController constants: the
// nominal hydraulics, the knee and hip cylinders, K4, the projection's bounds and rates,
// beta_emin); its derivative filter's bandwidth (rad/s) in `bandwidth`. `who` names the
// controller in errors.
inline Low parse_low(const nb::dict &l, const std::string &who, double &bandwidth) {
  const std::string wl = who + "['low']";
  Low low;
  low.hp = parse_hydraulics(nb::cast<nb::dict>(witem(l, "hydraulics", wl)));
  const nb::list cyls = nb::cast<nb::list>(witem(l, "cylinders", wl));
  if (cyls.size() != 2)
    throw std::invalid_argument(kWho + who + "'s L1 needs 2 cylinders (knee, hip)");
  for (size_t i = 0; i < 2; ++i) parse_cylinder(nb::cast<nb::dict>(cyls[i]), low.hp, wl, low.cyl[i]);
  low.K4 = Vec2(wget_v(l, "K4", wl, 2));
  low.proj.lower = wget_v(l, "lower", wl, 4);
  low.proj.upper = wget_v(l, "upper", wl, 4);
  low.proj.rate = wget_v(l, "rate", wl, 4);
  bandwidth = wget_f(l, "derivative_bandwidth", wl);
  low.beta_min = wget_f(l, "beta_min", wl);
  low.theta = Vec4(low.hp.be, low.hp.be, 0.0, 0.0);
  return low;
}

// A controller's own model (exodyn.walking.native.model_config's dict)
struct WalkingModelArgs {
  std::string urdf;
  double payload_mass = -1.0;  // < 0: the file's
  double gravity = 9.81;
  Vec9 damping = Vec9::Zero();
};
inline WalkingModelArgs parse_model(const nb::dict &pd, const std::string &w) {
  WalkingModelArgs a;
  a.urdf = nb::cast<std::string>(witem(pd, "urdf", w));
  const nb::object pm = witem(pd, "payload_mass", w);
  a.payload_mass = pm.is_none() ? -1.0 : nb::cast<double>(pm);
  a.gravity = wget_f(pd, "gravity", w);
  a.damping = wget_v(pd, "damping", w, 9);
  return a;
}

}  // namespace exodyn
