// exodyn native backend: the plant side of one stance-leg run (sim/loop/reference.py
// run_python without its controller), the one core of the closed loop (Simulator, loop.hpp)
// and of the plant stepped from Python (PlantStepper, plant_stepper.hpp).
//
// PlantRun reads the plant's part of the config dict of sim.backends.native_config (plant_leg,
// payload_changes, plant_hydraulics, plant_cylinders, interface, human, posture, dt, substeps,
// n_steps, pressure_margin, x0, integrator, tolerances, scale_floor, sensors) and does, per
// control period k, what the reference loop does around its controller call: the payload
// changes due at t_k, the measurement (noise row k), the spool start at the first command,
// the log of the plant's outputs with the applied command, the integration over
// [t_k, t_k + t_s] with the command held (zero-order hold) and the state check at t_k + t_s.

#pragma once

#include "base.hpp"
#include "config.hpp"
#include "integrator.hpp"
#include "plant.hpp"

#include <array>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace exodyn {

// The plant's logged signals (sim/model/signals.py PLANT_SIGNALS, then OPTIONAL_SIGNALS: F_f
// with friction, x_v with the spool, docs/design.md §7), each with its per-sample width; a
// width of 0 marks a scalar (logged with shape (n,)).
enum PlantSig {
  P_t, P_x_h, P_x_e, P_F_hm, P_tau_ez, P_q, P_dq, P_P1, P_P2, P_F_L, P_u, P_x_L, P_F_f, P_x_v,
  P_COUNT
};
struct SignalSpec {
  const char *name;
  int width;  // 0: a scalar
};
static const SignalSpec kPlantSignals[P_COUNT] = {
    {"t", 0},  {"x_h", 2}, {"x_e", 3}, {"F_hm", 2}, {"tau_ez", 0}, {"q", 3},   {"dq", 3},
    {"P1", 2}, {"P2", 2},  {"F_L", 2}, {"u", 2},    {"x_L", 2},    {"F_f", 2}, {"x_v", 2}};
constexpr int kFirstOptionalSignal = P_F_f;

// One logged signal: its samples flattened, with the shape of one sample.
struct SignalLog {
  std::vector<double> data;
  size_t width = 1;
  bool scalar = false;

  template <typename V>
  void push(const V &v) {
    for (Eigen::Index i = 0; i < v.size(); ++i) data.push_back(v[i]);
  }
  void push(double v) { data.push_back(v); }
  nb::object array(size_t n) const {
    return scalar ? to_numpy(data, {n}) : to_numpy(data, {n, width});
  }
  nb::tuple shape() const {
    return scalar ? nb::make_tuple() : nb::make_tuple(static_cast<long>(width));
  }
};

class PlantRun {
 public:
  Plant plant;

  // `who` names the class in errors (Simulator, PlantStepper).
  PlantRun(const nb::dict &cfg, const std::string &who) {
    const std::string w = "";
    legs_.push_back(std::make_unique<Leg>(parse_leg(get_d(cfg, "plant_leg", w), "plant_leg")));
    const nb::list changes = nb::cast<nb::list>(item(cfg, "payload_changes", w));
    for (size_t i = 0; i < changes.size(); ++i) {
      const nb::dict ch = nb::cast<nb::dict>(changes[i]);
      const std::string wi = "payload_changes[" + std::to_string(i) + "]";
      const double time = get_f(ch, "time", wi);
      legs_.push_back(std::make_unique<Leg>(parse_leg(get_d(ch, "leg", wi), wi + ".leg")));
      changes_.emplace_back(time, legs_.back().get());
    }
    plant.leg = legs_[0].get();
    plant.hp = parse_hyd(get_d(cfg, "plant_hydraulics", w), "plant_hydraulics");
    plant.cyl = parse_cylinders(nb::cast<nb::list>(item(cfg, "plant_cylinders", w)), plant.hp,
                                "plant_cylinders");
    const nb::dict itf = get_d(cfg, "interface", w);
    plant.K = get_v(itf, "stiffness", "interface", 2);
    plant.Bhm = get_v(itf, "damping", "interface", 2);
    plant.human = parse_traj(get_d(cfg, "human", w), 2, "human");
    plant.posture = parse_traj(get_d(cfg, "posture", w), 1, "posture");
    dt_ = get_f(cfg, "dt", w);
    substeps_ = nb::cast<long>(item(cfg, "substeps", w));
    n_steps_ = nb::cast<long>(item(cfg, "n_steps", w));
    margin_ = get_f(cfg, "pressure_margin", w);
    if (!(dt_ > 0.0) || substeps_ < 1 || n_steps_ < 0)
      throw std::invalid_argument("exodyn._native." + who +
                                  ": need dt > 0, substeps >= 1, n_steps >= 0");
    x0_ = get_v(cfg, "x0", w, plant.n_state());
    use_rk45_ = parse_integrator(cfg, w, plant.n_state(), rk45_, who);
    sensors_ = parse_sensors(get_d(cfg, "sensors", w), n_steps_, "sensors");
    for (int s = 0; s < P_COUNT; ++s) {
      logs_[static_cast<size_t>(s)].width = static_cast<size_t>(std::max(kPlantSignals[s].width, 1));
      logs_[static_cast<size_t>(s)].scalar = kPlantSignals[s].width == 0;
    }
  }
  PlantRun(const PlantRun &) = delete;
  PlantRun &operator=(const PlantRun &) = delete;

  // Rewind to t = 0: state x0, payload changes undone, sensor delay lines emptied, integrator
  // counters zeroed, logs cleared.
  void reset() {
    rk45_.reset();
    rk4_evaluations_ = 0;
    sensors_.reset();
    x_ = x0_;
    k_ = 0;
    change_idx_ = 0;
    plant.leg = legs_[0].get();
    for (auto &v : logs_) {
      v.data.clear();
      v.data.reserve(static_cast<size_t>(n_steps_ + 1) * v.width);
    }
    n_logged_ = 0;
  }

  // The payload changes due at t (sim/loop/reference.py: plant.with_leg at t >= time - 1e-12).
  void apply_changes(double t) {
    while (change_idx_ < changes_.size() && t >= changes_[change_idx_].first - 1e-12)
      plant.leg = changes_[change_idx_++].second;
  }

  // sim/loop/reference.py measure: the plant's outputs at (t_k, x) through the sensors
  // (sim/model/sensors.py, native/sensors.hpp: bias, noise row k, quantisation, delay).
  const Measurement &measure() {
    const double t = time();
    State d;
    plant.evaluate(t, x_, Vec2::Zero(), d, &out_);
    meas_ = Measurement{t, out_.force_xy, out_.tau_ez, out_.q, out_.dq, out_.p1, out_.p2};
    sensors_.apply(k_, meas_.force_xy, meas_.tau_ez, meas_.q, meas_.dq, meas_.p1, meas_.p2);
    return meas_;
  }
  const Measurement &measurement() const { return meas_; }

  // Period k with the applied command u (V): the spool starts at rest at the first command
  // (docs/design.md §7, sim/loop/reference.py), then the log of the measured outputs and u
  // (sim/loop/reference.py _log).
  void log(const Vec2 &u) {
    if (k_ == 0 && plant.hp.has_spool()) {
      x_[10] = u[0];
      x_[11] = u[1];
      x_[12] = 0.0;
      x_[13] = 0.0;
      out_.valve_position = u;
    }
    auto &L = logs_;
    L[P_t].push(time());
    L[P_x_h].push(out_.x_h);
    L[P_x_e].push(out_.x_e);
    L[P_F_hm].push(out_.force_xy);
    L[P_tau_ez].push(out_.tau_ez);
    L[P_q].push(out_.q);
    L[P_dq].push(out_.dq);
    L[P_P1].push(out_.p1);
    L[P_P2].push(out_.p2);
    L[P_F_L].push(out_.cylinder_force);
    L[P_x_L].push(out_.piston_position);
    L[P_u].push(u);
    if (logged(P_F_f)) L[P_F_f].push(out_.friction_force);
    if (logged(P_x_v)) L[P_x_v].push(out_.valve_position);
    ++n_logged_;
  }

  // The integration over [t_k, t_k + t_s] with u held (sim/loop/integrator.py: rk45, or rk4
  // with the scenario's substeps), Plant.check_state at t_k + t_s. Throws
  // StepFailure. The caller ends the period (end_period), after a failure too.
  void integrate(const Vec2 &u) {
    const double t = time();
    auto f = [&](double tt, const State &xx, State &dx) { plant.evaluate(tt, xx, u, dx, nullptr); };
    if (use_rk45_)
      rk45_.period(f, t, x_, dt_);
    else
      rk4_evaluations_ += rk4_period(f, t, x_, dt_, substeps_);
    plant.check_state(t + dt_, x_, margin_);
  }
  // Period k is over (integrated, failed, or the last one, k = n_steps, which only logs).
  void end_period() { ++k_; }

  // sim/model/signals.py signal_names: F_f with friction, x_v with the spool (docs/design.md §7)
  bool logged(int s) const {
    if (s == P_F_f) return plant.hp.has_friction();
    if (s == P_x_v) return plant.hp.has_spool();
    return true;
  }
  // The logged plant signals so far, into d.
  void logs(nb::dict &d) const {
    for (int s = 0; s < P_COUNT; ++s)
      if (logged(s)) d[kPlantSignals[s].name] = logs_[static_cast<size_t>(s)].array(n_logged());
  }
  // The per-sample shape of each logged plant signal, into d.
  void layout(nb::dict &d) const {
    for (int s = 0; s < P_COUNT; ++s)
      if (logged(s)) d[kPlantSignals[s].name] = logs_[static_cast<size_t>(s)].shape();
  }
  // sim/loop/reference.py: the integrator's counters (meta["integrator_stats"])
  void integrator_stats(nb::dict &d) const {
    d["evaluations"] = use_rk45_ ? rk45_.stats.evaluations : rk4_evaluations_;
    d["accepted"] = rk45_.stats.accepted;
    d["rejected"] = rk45_.stats.rejected;
    d["forced"] = rk45_.stats.forced;
  }

  double time() const { return static_cast<double>(k_) * dt_; }
  double dt() const { return dt_; }
  long period() const { return k_; }
  long n_steps() const { return n_steps_; }
  size_t n_logged() const { return static_cast<size_t>(n_logged_); }
  long changes_applied() const { return static_cast<long>(change_idx_); }
  const State &state() const { return x_; }
  double pressure_margin() const { return margin_; }
  Sensors &sensors() { return sensors_; }
  const Sensors &sensors() const { return sensors_; }

 private:
  std::vector<std::unique_ptr<Leg>> legs_;  // 0: plant, 1..: after each payload change
  std::vector<std::pair<double, Leg *>> changes_;
  double dt_ = 1e-3, margin_ = 1e6;
  long substeps_ = 20, n_steps_ = 0;
  bool use_rk45_ = false;
  Rk45<State> rk45_;  // sim/loop/integrator.py Rk45 (the plant state type of Plant::evaluate)
  long rk4_evaluations_ = 0;
  State x0_, x_;
  Sensors sensors_;  // bias, noise, quantisation, delay of the measured quantities
  long k_ = 0, n_logged_ = 0;
  size_t change_idx_ = 0;
  Measurement meas_;
  PlantOutputs out_;
  std::array<SignalLog, P_COUNT> logs_;
};

}  // namespace exodyn
