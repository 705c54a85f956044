// exodyn native backend: the plant of one scenario stepped one control period at a time with a
// command given from outside (sim/loop.py run_python with the controller taken out), so that a
// controller written in Python (arc.Controller) runs on the compiled plant.
//
// PlantStepper takes the config dict of the Simulator (sim.backends.native_config; its
// "nominal_leg" and "controller" entries are not read) and does, per control period k, what
// the reference loop does around its controller call: the payload changes due at t_k, the
// measurement (noise row k), the log of the plant's outputs with the command, the RK4 substeps
// over [t_k, t_k + t_s] with the command held (zero-order hold) and the state check at t_k + t_s.

#pragma once

#include "base.hpp"
#include "config.hpp"
#include "integrator.hpp"
#include "plant.hpp"

#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace exodyn {

// The plant signals a PlantStepper logs (sim/loop.py SIGNAL_NAMES without the controller's).
// F_f and x_v only with friction / with the spool (sim/loop.py signal_names, docs/design.md §7).
enum PlantSig {
  P_t, P_x_h, P_x_e, P_F_hm, P_tau_ez, P_q, P_dq, P_P1, P_P2, P_F_L, P_u, P_x_L, P_F_f, P_x_v,
  P_COUNT
};
static const char *kPlantSigNames[P_COUNT] = {"t",  "x_h", "x_e", "F_hm", "tau_ez", "q",   "dq",
                                              "P1", "P2",  "F_L", "u",    "x_L",    "F_f", "x_v"};
static const int kPlantSigCols[P_COUNT] = {1, 2, 3, 2, 1, 3, 3, 2, 2, 2, 2, 2, 2, 2};

class PlantStepper {
 public:
  explicit PlantStepper(const nb::dict &cfg) {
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
    plant_.leg = legs_[0].get();
    plant_.hp = parse_hyd(get_d(cfg, "plant_hydraulics", w), "plant_hydraulics");
    plant_.cyl = parse_cylinders(nb::cast<nb::list>(item(cfg, "plant_cylinders", w)), plant_.hp,
                                 "plant_cylinders");
    const nb::dict itf = get_d(cfg, "interface", w);
    plant_.K = get_v(itf, "stiffness", "interface", 2);
    plant_.Bhm = get_v(itf, "damping", "interface", 2);
    plant_.human = parse_traj(get_d(cfg, "human", w), 2, "human");
    plant_.posture = parse_traj(get_d(cfg, "posture", w), 1, "posture");
    dt_ = get_f(cfg, "dt", w);
    substeps_ = nb::cast<long>(item(cfg, "substeps", w));
    n_steps_ = nb::cast<long>(item(cfg, "n_steps", w));
    margin_ = get_f(cfg, "pressure_margin", w);
    if (!(dt_ > 0.0) || substeps_ < 1 || n_steps_ < 0)
      throw std::invalid_argument(
          "exodyn._native.PlantStepper: need dt > 0, substeps >= 1, n_steps >= 0");
    x0_ = get_v(cfg, "x0", w, plant_.n_state());
    use_rk45_ = parse_integrator(cfg, w, plant_.n_state(), rk45_, "PlantStepper");
    sensors_ = parse_sensors(get_d(cfg, "sensors", w), n_steps_, "sensors");
    reset();
  }
  PlantStepper(const PlantStepper &) = delete;
  PlantStepper &operator=(const PlantStepper &) = delete;

  // Rewind to t = 0: state x0, payload changes undone, sensor delay lines emptied, logs
  // cleared.
  void reset() {
    rk45_.reset();
    rk4_evaluations_ = 0;
    sensors_.reset();
    x_ = x0_;
    k_ = 0;
    change_idx_ = 0;
    measured_ = -1;
    plant_.leg = legs_[0].get();
    for (auto &v : logs_) {
      v.clear();
      v.reserve(static_cast<size_t>(n_steps_ + 1) * 3);
    }
    n_logged_ = 0;
  }

  // The measurement of period k (sim/loop.py measure): for k > 0 the payload changes due at
  // t_k are applied first (at k = 0 the reference measures the plant it starts with). Returns
  // (t, force_xy, tau_ez, q, dq, p1, p2), the fields of arc.Measurement. Throws StepFailure.
  nb::tuple measure() {
    if (k_ > n_steps_)
      throw std::invalid_argument("exodyn._native.PlantStepper.measure: the run is over (" +
                                  std::to_string(n_steps_) + " periods advanced)");
    if (measured_ == k_)  // measured already: the same sample (the delay lines advance once)
      return nb::make_tuple(meas_.t, meas_.force_xy, meas_.tau_ez, meas_.q, meas_.dq, meas_.p1,
                            meas_.p2);
    const double t = time();
    if (k_ > 0) apply_changes(t);
    State d;
    plant_.evaluate(t, x_, Vec2::Zero(), d, &out_);
    meas_ = Measurement{t, out_.force_xy, out_.tau_ez, out_.q, out_.dq, out_.p1, out_.p2};
    // the sensors (sim/model/sensors.py, native/sensors.hpp): bias, noise row k, quantisation, delay
    sensors_.apply(k_, meas_.force_xy, meas_.tau_ez, meas_.q, meas_.dq, meas_.p1, meas_.p2);
    measured_ = k_;
    return nb::make_tuple(meas_.t, meas_.force_xy, meas_.tau_ez, meas_.q, meas_.dq, meas_.p1,
                          meas_.p2);
  }

  // Period k with the command u (V) held: the payload changes due at t_k, the log of the
  // measured period's plant outputs and u, then (k < n_steps) the RK4 substeps over
  // [t_k, t_k + t_s] and Plant.check_state at t_k + t_s. The last period (k = n_steps) only
  // logs. Returns True while periods remain. Throws StepFailure (the log of period k is kept).
  bool advance(const Vec2 &u) {
    if (measured_ != k_)
      throw std::invalid_argument("exodyn._native.PlantStepper.advance: call measure() for "
                                  "period " + std::to_string(k_) + " first");
    const double t = time();
    apply_changes(t);
    if (k_ == 0 && plant_.hp.has_spool()) {
      // the spool starts at rest at the first command (docs/design.md §7, sim/loop.py)
      x_[10] = u[0];
      x_[11] = u[1];
      x_[12] = 0.0;
      x_[13] = 0.0;
      out_.valve_position = u;
    }
    log(t, u);
    const long k = k_++;
    if (k == n_steps_) return false;
    {
      nb::gil_scoped_release release;
      if (use_rk45_)
        rk45_.period([&](double tt, const State &xx, State &dx) {
          plant_.evaluate(tt, xx, u, dx, nullptr);
        }, t, x_, dt_);
      else
        rk4(t, u);
      plant_.check_state(t + dt_, x_, margin_);
    }
    return true;
  }

  nb::dict logs() const {
    nb::dict d;
    const size_t n = static_cast<size_t>(n_logged_);
    for (int s = 0; s < P_COUNT; ++s) {
      if ((s == P_F_f && !plant_.hp.has_friction()) || (s == P_x_v && !plant_.hp.has_spool()))
        continue;
      const auto &v = logs_[static_cast<size_t>(s)];
      if (s == P_t || s == P_tau_ez)
        d[kPlantSigNames[s]] = to_numpy(v, {n});
      else
        d[kPlantSigNames[s]] = to_numpy(v, {n, static_cast<size_t>(kPlantSigCols[s])});
    }
    return d;
  }

  double time() const { return static_cast<double>(k_) * dt_; }
  long period() const { return k_; }
  long n_steps() const { return n_steps_; }
  long changes_applied() const { return static_cast<long>(change_idx_); }
  VecX state() const { return VecX(x_); }
  // sim/loop.py: the integrator's counters (meta["integrator_stats"])
  nb::dict integrator_stats() const {
    nb::dict d;
    d["evaluations"] = use_rk45_ ? rk45_.stats.evaluations : rk4_evaluations_;
    d["accepted"] = rk45_.stats.accepted;
    d["rejected"] = rk45_.stats.rejected;
    d["forced"] = rk45_.stats.forced;
    return d;
  }

 private:
  std::vector<std::unique_ptr<Leg>> legs_;  // 0: plant, 1..: after each payload change
  std::vector<std::pair<double, Leg *>> changes_;
  Plant plant_;
  double dt_ = 1e-3, margin_ = 1e6;
  long substeps_ = 20, n_steps_ = 0;
  bool use_rk45_ = false;
  Rk45<State> rk45_;  // sim/loop/integrator.py Rk45 (the plant state type of Plant::evaluate)
  long rk4_evaluations_ = 0;
  State x0_, x_;
  Sensors sensors_;  // bias, noise, quantisation, delay of the measured quantities
  long k_ = 0, n_logged_ = 0, measured_ = -1;
  size_t change_idx_ = 0;
  Measurement meas_;
  PlantOutputs out_;
  std::array<std::vector<double>, P_COUNT> logs_;

  void apply_changes(double t) {
    while (change_idx_ < changes_.size() && t >= changes_[change_idx_].first - 1e-12)
      plant_.leg = changes_[change_idx_++].second;
  }

  template <typename V>
  void push(PlantSig s, const V &v) {
    auto &dst = logs_[static_cast<size_t>(s)];
    for (Eigen::Index i = 0; i < v.size(); ++i) dst.push_back(v[i]);
  }

  // sim/loop.py _log, the plant's part
  void log(double t, const Vec2 &u) {
    logs_[P_t].push_back(t);
    push(P_x_h, out_.x_h);
    push(P_x_e, out_.x_e);
    push(P_F_hm, out_.force_xy);
    logs_[P_tau_ez].push_back(out_.tau_ez);
    push(P_q, out_.q);
    push(P_dq, out_.dq);
    push(P_P1, out_.p1);
    push(P_P2, out_.p2);
    push(P_F_L, out_.cylinder_force);
    push(P_x_L, out_.piston_position);
    push(P_u, u);
    if (plant_.hp.has_friction()) push(P_F_f, out_.friction_force);
    if (plant_.hp.has_spool()) push(P_x_v, out_.valve_position);
    ++n_logged_;
  }

  // The RK4 substeps of run_python over one control period from t with u held (the same
  // arithmetic as Simulator::rk4, exodyn/plant.py Plant.rk4_step).
  void rk4(double t, const Vec2 &u) {
    const double h = dt_ / static_cast<double>(substeps_);
    const double hh = 0.5 * h;
    const double h6 = h / 6.0;
    State k1, k2, k3, k4, xs;
    for (long j = 0; j < substeps_; ++j) {
      const double tj = t + static_cast<double>(j) * h;
      plant_.evaluate(tj, x_, u, k1, nullptr);
      xs = x_ + hh * k1;
      plant_.evaluate(tj + 0.5 * h, xs, u, k2, nullptr);
      xs = x_ + hh * k2;
      plant_.evaluate(tj + 0.5 * h, xs, u, k3, nullptr);
      xs = x_ + h * k3;
      plant_.evaluate(tj + h, xs, u, k4, nullptr);
      State sum = k1 + 2.0 * k2;
      sum = sum + 2.0 * k3;
      sum = sum + k4;
      x_ = x_ + h6 * sum;
    }
    rk4_evaluations_ += 4 * substeps_;
  }
};

}  // namespace exodyn
