// exodyn native backend: reading the config dict that Python builds (sim/backends native_config), numpy conversion.

#pragma once

#include "hydraulics.hpp"
#include "integrator.hpp"
#include "leg.hpp"
#include "projection.hpp"
#include "sensors.hpp"
#include "trajectory.hpp"

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <initializer_list>
#include <string>
#include <vector>

namespace nb = nanobind;

namespace exodyn {

inline nb::object to_numpy(const std::vector<double> &v, std::initializer_list<size_t> shape) {
  auto *heap = new std::vector<double>(v);
  if (heap->empty()) heap->push_back(0.0);  // a valid data pointer for a 0-element array
  nb::capsule owner(heap, [](void *p) noexcept { delete static_cast<std::vector<double> *>(p); });
  nb::ndarray<nb::numpy, double> arr(heap->data(), shape, owner);
  return arr.cast();
}

// ---------------------------------------------------------------------------------------------
// Config access
// ---------------------------------------------------------------------------------------------
inline nb::object item(const nb::dict &d, const char *key, const std::string &where) {
  if (!d.contains(key))
    throw std::invalid_argument("exodyn._native.Simulator: config " + where + " has no key '" +
                                key + "'");
  return d[key];
}
inline double get_f(const nb::dict &d, const char *key, const std::string &where) {
  return nb::cast<double>(item(d, key, where));
}
inline VecX get_v(const nb::dict &d, const char *key, const std::string &where, long n = -1) {
  VecX v = nb::cast<VecX>(item(d, key, where));
  if (n >= 0 && v.size() != n)
    throw std::invalid_argument("exodyn._native.Simulator: config " + where + "['" + key +
                                "'] has size " + std::to_string(v.size()) + ", expected " +
                                std::to_string(n));
  return v;
}
inline MatXR get_m(const nb::dict &d, const char *key, const std::string &where) {
  return nb::cast<MatXR>(item(d, key, where));
}
inline nb::dict get_d(const nb::dict &d, const char *key, const std::string &where) {
  return nb::cast<nb::dict>(item(d, key, where));
}

inline LegSpec parse_leg(const nb::dict &d, const std::string &where) {
  LegSpec s;
  s.urdf = nb::cast<std::string>(item(d, "urdf", where));
  s.gravity = get_f(d, "gravity", where);
  s.damping = get_v(d, "damping", where, 3);
  s.added_payload_mass = get_f(d, "added_payload_mass", where);
  s.link_lengths = get_v(d, "link_lengths", where, 3);
  return s;
}

inline HydParams parse_hyd(const nb::dict &d, const std::string &w) {
  HydParams p;
  p.ps = get_f(d, "supply_pressure", w);
  p.pr = get_f(d, "tank_pressure", w);
  p.be = get_f(d, "bulk_modulus", w);
  p.stroke = get_f(d, "stroke", w);
  p.vdead = get_f(d, "dead_volume", w);
  p.kq = get_f(d, "flow_gain", w);
  p.dp0 = get_f(d, "laminar_pressure_drop", w);
  p.valve_limit = get_f(d, "valve_limit", w);
  p.wv = get_f(d, "valve_bandwidth", w);
  p.zv = get_f(d, "valve_damping", w);
  p.Fc = get_f(d, "coulomb_friction", w);
  p.Fs = get_f(d, "static_friction", w);
  p.vs = get_f(d, "stribeck_velocity", w);
  p.vt = get_f(d, "friction_smoothing_velocity", w);
  p.bv = get_f(d, "viscous_friction", w);
  p.cli = get_f(d, "internal_leakage", w);
  p.eps = get_f(d, "air_fraction", w);
  return p;
}

std::array<Cylinder, 2> parse_cylinders(const nb::list &l, const HydParams &hp,
                                        const std::string &w) {
  if (l.size() != 2) throw std::invalid_argument("exodyn._native.Simulator: " + w + " needs 2 cylinders");
  std::array<Cylinder, 2> out;
  for (size_t i = 0; i < 2; ++i) {
    const nb::dict d = nb::cast<nb::dict>(l[i]);
    const std::string wi = w + "[" + std::to_string(i) + "]";
    Cylinder &c = out[i];
    c.name = nb::cast<std::string>(item(d, "name", wi));
    c.A1 = get_f(d, "A1", wi);
    c.A2 = get_f(d, "A2", wi);
    c.A1sq = get_f(d, "A1sq", wi);
    c.A2sq = get_f(d, "A2sq", wi);
    c.ab = get_f(d, "ab", wi);
    c.a2b2 = get_f(d, "a2b2", wi);
    c.phi0 = get_f(d, "phi0", wi);
    c.l_ret = get_f(d, "l_retracted", wi);
    c.hp = hp;
    c.ideal_chambers = hp.cli == 0.0 && hp.eps == 0.0;
  }
  return out;
}

inline Trajectory parse_traj(const nb::dict &d, int dim, const std::string &w) {
  Trajectory tr;
  tr.dim = dim;
  const std::string kind = nb::cast<std::string>(item(d, "kind", w));
  if (kind == "sinusoids") {
    tr.offset = get_v(d, "offset", w, dim);
    tr.omega = get_v(d, "omega", w);
    tr.phase = get_v(d, "phase", w, tr.omega.size());
    MatXR amp = get_m(d, "amplitude", w);
    if (amp.rows() != tr.omega.size() || (amp.rows() > 0 && amp.cols() != dim))
      throw std::invalid_argument("exodyn._native.Simulator: " + w + " amplitude has a wrong shape");
    tr.amplitude = amp;
  } else if (kind == "ppoly") {
    tr.sampled = true;
    tr.breaks = get_v(d, "breaks", w);
    tr.c0 = get_m(d, "c0", w);
    tr.c1 = get_m(d, "c1", w);
    tr.c2 = get_m(d, "c2", w);
    tr.first = get_v(d, "first", w, dim);
    tr.last = get_v(d, "last", w, dim);
    const Eigen::Index m = tr.breaks.size() - 1;
    if (m < 1 || tr.c0.cols() != m * dim || tr.c1.cols() != m * dim || tr.c2.cols() != m * dim)
      throw std::invalid_argument("exodyn._native.Simulator: " + w + " PPoly coefficients have a wrong shape");
  } else {
    throw std::invalid_argument("exodyn._native.Simulator: " + w + " has unknown kind '" + kind +
                                "' (sinusoids or ppoly)");
  }
  return tr;
}

inline Projection parse_proj(const nb::dict &d, const std::string &w, long n) {
  Projection p;
  p.lower = get_v(d, "lower", w, n);
  p.upper = get_v(d, "upper", w, n);
  p.rate = get_v(d, "rate", w, n);
  return p;
}

// sim/backends native_config "sensors": one table per quantity (noise, bias, resolution,
// delay), noise_active and the noise draws (n_steps + 1 rows, 12 or 13 columns: sim/model/sensors.py).
inline Sensors parse_sensors(const nb::dict &d, long n_steps, const std::string &w) {
  static const char *names[Sensors::COUNT] = {"force", "position", "velocity", "pressure", "torque"};
  static const int first[Sensors::COUNT] = {0, 2, 5, 8, 12};
  Sensors s;
  for (int i = 0; i < Sensors::COUNT; ++i) {
    const nb::dict c = get_d(d, names[i], w);
    const std::string wi = w + "." + names[i];
    SensorChannel &ch = s.ch[static_cast<size_t>(i)];
    ch.noise = get_f(c, "noise", wi);
    ch.bias = get_f(c, "bias", wi);
    ch.resolution = get_f(c, "resolution", wi);
    ch.delay = nb::cast<long>(item(c, "delay", wi));
    ch.first = first[i];
    if (!(ch.noise >= 0.0) || !(ch.resolution >= 0.0) || ch.delay < 0 || !std::isfinite(ch.bias))
      throw std::invalid_argument("exodyn._native.Simulator: " + wi +
                                  ": need noise >= 0, resolution >= 0, delay >= 0, finite bias");
  }
  s.noise_active = nb::cast<bool>(item(d, "noise_active", w));
  if (s.noise_active) {
    s.samples = get_m(d, "samples", w);
    const long cols = s.ch[Sensors::TORQUE].noise > 0.0 ? 13 : 12;
    if (s.samples.rows() != n_steps + 1 || s.samples.cols() != cols)
      throw std::invalid_argument("exodyn._native.Simulator: " + w + " samples must have shape "
                                  "(n_steps + 1, " + std::to_string(cols) + ")");
  }
  return s;
}

// The plant integrator of a config (sim/backends/native.py native_config): "rk4" (returns
// false) or "rk45" (returns true, with rk45's tolerances and the error norm's full scales
// scale_floor, sim/loop/integrator.py Rk45; docs/design.md §6). ``who`` names the class in errors.
// With ``defaults``, a config without tolerances keeps AdaptiveTolerances' (DEFAULT_TOLERANCES)
// and one without scale_floor has none.
template <typename StateT>
bool parse_integrator(const nb::dict &cfg, const std::string &w, Eigen::Index n_state,
                      Rk45<StateT> &rk45, const std::string &who, bool defaults = false) {
  const std::string integ = nb::cast<std::string>(item(cfg, "integrator", w));
  if (integ == "rk4") return false;
  if (integ != "rk45")
    throw std::invalid_argument("exodyn._native." + who +
                                ": integrator must be 'rk45' or 'rk4', got '" + integ + "'");
  rk45.scale_floor.resize(0);
  if (defaults && !cfg.contains("tolerances") && !cfg.contains("scale_floor")) return true;
  const nb::dict tl = get_d(cfg, "tolerances", w);
  rk45.tol.rtol = get_f(tl, "rtol", "tolerances");
  rk45.tol.atol = get_f(tl, "atol", "tolerances");
  rk45.tol.max_level = static_cast<int>(nb::cast<long>(item(tl, "max_level", "tolerances")));
  if (!(rk45.tol.rtol > 0.0 && rk45.tol.rtol < 1.0) || !(rk45.tol.atol > 0.0) ||
      rk45.tol.max_level < 0 || rk45.tol.max_level > 30)
    throw std::invalid_argument("exodyn._native." + who +
                                ": need 0 < rtol < 1, atol > 0, 0 <= max_level <= 30");
  const VecX floor = get_v(cfg, "scale_floor", w);
  if (floor.size() != 0 && floor.size() != n_state)
    throw std::invalid_argument("exodyn._native." + who + ": config['scale_floor'] has size " +
                                std::to_string(floor.size()) + ", expected 0 or " +
                                std::to_string(n_state));
  rk45.scale_floor = floor;
  return true;
}

}  // namespace exodyn
