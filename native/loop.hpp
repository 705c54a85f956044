// exodyn native backend: one scenario's closed loop: logged signals and the Simulator (sim/loop.py).

#pragma once

#include "config.hpp"
#include "controller_config.hpp"
#include "controller_set.hpp"
#include "integrator.hpp"
#include "plant.hpp"

#include <chrono>
#include <memory>
#include <string>
#include <vector>

namespace exodyn {

// ---------------------------------------------------------------------------------------------
// Logged signals (sim/loop.py SIGNAL_NAMES and _log)
// ---------------------------------------------------------------------------------------------
enum Sig {
  S_t, S_x_h, S_x_e, S_F_hm, S_tau_ez, S_q, S_dq, S_P1, S_P2, S_F_L, S_u, S_u_cmd, S_theta_F,
  S_theta_q, S_theta_u, S_z1a, S_z2, S_z3, S_z4, S_x_m, S_dx_m, S_tau_actd, S_F_Ld, S_x_L,
  S_F_f, S_x_v,  // sim/loop.py OPTIONAL_SIGNALS: logged only with friction / with the spool
  S_COUNT
};
static const char *kSigNames[S_COUNT] = {
    "t",  "x_h",     "x_e",     "F_hm",     "tau_ez",  "q",   "dq",   "P1",
    "P2", "F_L",     "u",       "u_cmd",    "theta_F", "theta_q", "theta_u", "z1a",
    "z2", "z3",      "z4",      "x_m",      "dx_m",    "tau_actd", "F_Ld", "x_L",
    "F_f", "x_v"};


// ---------------------------------------------------------------------------------------------
// The simulator: one scenario's closed loop (sim/loop.py run_python)
// ---------------------------------------------------------------------------------------------
class Simulator {
 public:
  explicit Simulator(const nb::dict &cfg) {
    const std::string w = "";
    legs_.push_back(std::make_unique<Leg>(parse_leg(get_d(cfg, "nominal_leg", w), "nominal_leg")));
    legs_.push_back(std::make_unique<Leg>(parse_leg(get_d(cfg, "plant_leg", w), "plant_leg")));
    const nb::list changes = nb::cast<nb::list>(item(cfg, "payload_changes", w));
    for (size_t i = 0; i < changes.size(); ++i) {
      const nb::dict ch = nb::cast<nb::dict>(changes[i]);
      const std::string wi = "payload_changes[" + std::to_string(i) + "]";
      const double time = get_f(ch, "time", wi);
      legs_.push_back(std::make_unique<Leg>(parse_leg(get_d(ch, "leg", wi), wi + ".leg")));
      changes_.emplace_back(time, legs_.back().get());
    }
    plant_.leg = legs_[1].get();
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
      throw std::invalid_argument("exodyn._native.Simulator: need dt > 0, substeps >= 1, n_steps >= 0");
    x0_ = get_v(cfg, "x0", w, plant_.n_state());
    use_rk45_ = parse_integrator(cfg, w, plant_.n_state(), rk45_, "Simulator");

    sensors_ = parse_sensors(get_d(cfg, "sensors", w), n_steps_, "sensors");

    parse_controller(get_d(cfg, "controller", w));
    reset();
  }

  // --- single pieces, for the equivalence tests -------------------------------------------
  // the plant state from Python: 10 entries, 14 with the spool (Plant.state_size)
  State state_arg(const VecX &x, const char *what) const {
    if (x.size() != plant_.n_state())
      throw std::invalid_argument(std::string("exodyn._native.Simulator.") + what + ": state has " +
                                  std::to_string(x.size()) + " entries, expected " +
                                  std::to_string(plant_.n_state()));
    return State(x);
  }

  VecX derivatives(double t, const VecX &x, const Vec2 &u) {
    const State xs = state_arg(x, "derivatives");
    State d;
    call_guarded([&] { plant_.evaluate(t, xs, u, d, nullptr); });
    return VecX(d);
  }

  nb::dict outputs(double t, const VecX &x, const Vec2 &u) {
    const State xs = state_arg(x, "outputs");
    State d;
    PlantOutputs o;
    call_guarded([&] { plant_.evaluate(t, xs, u, d, &o); });
    nb::dict r;
    r["x_e"] = o.x_e;
    r["dx_e"] = o.dx_e;
    r["q"] = o.q;
    r["dq"] = o.dq;
    r["x_h"] = o.x_h;
    r["dx_h"] = o.dx_h;
    r["force_xy"] = o.force_xy;
    r["tau_ez"] = o.tau_ez;
    r["p1"] = o.p1;
    r["p2"] = o.p2;
    r["cylinder_force"] = o.cylinder_force;
    r["piston_position"] = o.piston_position;
    r["ddx_ez"] = o.ddx_ez;
    r["friction_force"] = o.friction_force;
    r["valve_position"] = o.valve_position;
    return r;
  }

  void check_state(double t, const VecX &x) {
    const State xs = state_arg(x, "check_state");
    call_guarded([&] { plant_.check_state(t, xs, margin_); });
  }

  std::tuple<Vec2, Eigen::Matrix<double, 2, 4>, Eigen::Matrix<double, 2, 3>> regressor(
      const Vec3 &q, const Vec3 &dq, const Vec2 &dx_r, const Vec2 &ddx_r, bool reference) {
    if (!ctrl_.middle.regressor)
      throw std::invalid_argument("exodyn._native.Simulator.regressor: the controller set has no "
                                  "regressor (C1); build the simulator with c2 or c3");
    Vec2 f0;
    Eigen::Matrix<double, 2, 4> Y;
    Eigen::Matrix<double, 2, 3> Y_B;
    Mat3 J, dJ;
    ctrl_.leg->kin(q, dq, J, dJ);
    if (reference)
      ctrl_.middle.regressor->evaluate_reference(q, dq, dx_r, ddx_r, J, dJ, f0, Y, Y_B);
    else
      ctrl_.middle.regressor->evaluate(q, dq, dx_r, ddx_r, J, dJ, f0, Y, Y_B);
    return {f0, Y, Y_B};
  }

  Vec4 beta_nominal() const {
    return ctrl_.middle.regressor ? ctrl_.middle.regressor->beta_nominal : Vec4::Zero();
  }

  void controller_initialise(double t, const Vec2 &F, double tau_ez, const Vec3 &q,
                             const Vec3 &dq, const Vec2 &p1, const Vec2 &p2) {
    const Measurement m{t, F, tau_ez, q, dq, p1, p2};
    call_guarded([&] { ctrl_.initialise(m); });
  }

  Vec2 controller_step(double t, const Vec2 &F, double tau_ez, const Vec3 &q, const Vec3 &dq,
                       const Vec2 &p1, const Vec2 &p2) {
    const Measurement m{t, F, tau_ez, q, dq, p1, p2};
    Vec2 u;
    call_guarded([&] { u = ctrl_.step(m); });
    return u;
  }

  nb::dict controller_signals() const {
    nb::dict s;
    s["x_m"] = ctrl_.x_m;
    s["dx_m"] = ctrl_.dxm_hat;
    s["z1a"] = ctrl_.high.z1a;
    s["z2"] = ctrl_.middle.z2;
    s["z3"] = ctrl_.middle.z3;
    s["z4"] = ctrl_.low.z4;
    s["tau_actd"] = ctrl_.tau_actd;
    s["F_Ld"] = ctrl_.low.F_Ld;
    s["u_cmd"] = ctrl_.low.u_cmd;
    s["theta_F"] = ctrl_.high.theta;
    s["theta_q"] = VecX(ctrl_.middle.theta);
    s["theta_u"] = ctrl_.low.theta;
    return s;
  }

  // sim/model/sensors.py SensorChain.apply over a sequence of true values, with a fresh copy of the
  // run's sensors (noise row k for row k): rows [F (2), tau_ez, q (3), dq (3), P1 (2), P2 (2)].
  MatXR sensor_sequence(const MatXR &truth) const {
    if (truth.cols() != 13)
      throw std::invalid_argument("exodyn._native.Simulator.sensor_sequence: need 13 columns");
    if (sensors_.noise_active && truth.rows() > sensors_.samples.rows())
      throw std::invalid_argument("exodyn._native.Simulator.sensor_sequence: more rows than noise samples");
    Sensors s = sensors_;
    s.reset();
    MatXR out(truth.rows(), 13);
    for (Eigen::Index k = 0; k < truth.rows(); ++k) {
      const auto r = truth.row(k);
      Vec2 F(r[0], r[1]), p1(r[9], r[10]), p2(r[11], r[12]);
      double tau = r[2];
      Vec3 q(r[3], r[4], r[5]), dq(r[6], r[7], r[8]);
      s.apply(static_cast<long>(k), F, tau, q, dq, p1, p2);
      out.row(k) << F[0], F[1], tau, q[0], q[1], q[2], dq[0], dq[1], dq[2], p1[0], p1[1], p2[0], p2[1];
    }
    return out;
  }

  // --- timing, for benchmarks/ (defined in timing.hpp) ----------------------------------
  nb::dict time_pieces(const VecX &times, const MatXR &states, const MatXR &inputs, long n);
  double time_controller(const MatXR &meas, long passes);


  // --- the closed loop -------------------------------------------------------------------
  // Start a run: state x0, payload changes rewound, sensor delay lines emptied, first
  // measurement (noise row 0), controller initialised, logs cleared.
  void reset() {
    x_ = x0_;
    k_ = 0;
    change_idx_ = 0;
    plant_.leg = legs_[1].get();
    status_ = "running";
    failure_.reset();
    for (auto &v : logs_) v.clear();
    for (auto &v : logs_) v.reserve(static_cast<size_t>(n_steps_ + 1) * 4);
    n_logged_ = 0;
    rk45_.reset();
    rk4_evaluations_ = 0;
    sensors_.reset();
    call_guarded([&] {
      measure(0.0);
      ctrl_.initialise(meas_);
    });
  }

  // Advance by up to n iterations of the loop of run_python (measure, control, log, RK4
  // substeps, check); iteration k = n_steps only logs. Checks for Ctrl-C every 64 iterations.
  nb::dict run(long n) {
    {
      nb::gil_scoped_release release;
      run_impl(n);
    }
    nb::dict r;
    r["status"] = status_;
    r["iterations"] = k_;
    r["n_logged"] = n_logged_;
    r["changes_applied"] = static_cast<long>(change_idx_);
    r["periods"] = std::min(k_, n_steps_) - ((status_ == "diverged" || status_ == "error") ? 1 : 0);
    r["evaluations"] = use_rk45_ ? rk45_.stats.evaluations : rk4_evaluations_;
    r["accepted"] = rk45_.stats.accepted;
    r["rejected"] = rk45_.stats.rejected;
    r["forced"] = rk45_.stats.forced;
    if (failure_) {
      r["kind"] = failure_->kind;
      r["name"] = failure_->name;
      r["message"] = failure_->message;
      r["t"] = failure_->t;
      r["index"] = failure_->index;
      r["values"] = failure_->values;
    }
    return r;
  }

  nb::dict logs() const {
    nb::dict d;
    const size_t n = static_cast<size_t>(n_logged_);
    for (int s = 0; s < S_COUNT; ++s) {
      if (!logged(static_cast<Sig>(s))) continue;
      const size_t cols = static_cast<size_t>(cols_[static_cast<size_t>(s)]);
      if (s == S_t || s == S_tau_ez)
        d[kSigNames[s]] = to_numpy(logs_[static_cast<size_t>(s)], {n});
      else
        d[kSigNames[s]] = to_numpy(logs_[static_cast<size_t>(s)], {n, cols});
    }
    return d;
  }

  VecX state() const { return VecX(x_); }
  long n_steps() const { return n_steps_; }

 private:
  std::vector<std::unique_ptr<Leg>> legs_;  // 0: nominal (controllers), 1: plant, 2..: payload
  std::vector<std::pair<double, Leg *>> changes_;
  Plant plant_;
  ControllerSet ctrl_;
  double dt_ = 1e-3, margin_ = 1e6;
  long substeps_ = 20, n_steps_ = 0;
  bool use_rk45_ = false;
  using PlantState = State;  // the state type of Plant::evaluate; the integrator is generic
  Rk45<PlantState> rk45_;
  long rk4_evaluations_ = 0;
  State x0_, x_;
  Sensors sensors_;  // bias, noise, quantisation, delay of the measured quantities
  long k_ = 0, n_logged_ = 0;
  size_t change_idx_ = 0;
  std::string status_ = "running";
  std::unique_ptr<StepFailure> failure_;
  Measurement meas_;
  PlantOutputs out_;
  std::array<std::vector<double>, S_COUNT> logs_;
  std::array<int, S_COUNT> cols_{};

  template <typename F>
  static void call_guarded(F &&f) {
    try {
      f();
    } catch (const StepFailure &e) {
      if (e.kind == "parameter")  // an initial estimate outside its bounds: ValueError
        throw std::invalid_argument("exodyn._native: " + e.kind + ": " + e.message);
      throw std::runtime_error("exodyn._native: " + e.kind + ": " + e.message);
    }
  }

  void parse_controller(const nb::dict &c) {
    parse_controller_set(c, legs_[0].get(), dt_, ctrl_);  // controller_config.hpp
    const Middle &m = ctrl_.middle;
    const int nq = (m.kind == Middle::C1) ? 0 : 9;
    cols_ = {1, 2, 3, 2, 1, 3, 3, 2, 2, 2, 2, 2, 4, nq, 4, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2};
  }

  // sim/loop.py signal_names: F_f with friction, x_v with the spool (docs/design.md §7)
  bool logged(Sig s) const {
    if (s == S_F_f) return plant_.hp.has_friction();
    if (s == S_x_v) return plant_.hp.has_spool();
    return true;
  }

  // sim/loop.py measure: the plant's outputs through the sensors (sim/model/sensors.py)
  void measure(double t) {
    State d;
    plant_.evaluate(t, x_, Vec2::Zero(), d, &out_);
    meas_.t = t;
    meas_.force_xy = out_.force_xy;
    meas_.tau_ez = out_.tau_ez;
    meas_.q = out_.q;
    meas_.dq = out_.dq;
    meas_.p1 = out_.p1;
    meas_.p2 = out_.p2;
    sensors_.apply(k_, meas_.force_xy, meas_.tau_ez, meas_.q, meas_.dq, meas_.p1, meas_.p2);
  }

  template <typename V>
  void push(Sig s, const V &v) {
    auto &dst = logs_[static_cast<size_t>(s)];
    for (Eigen::Index i = 0; i < v.size(); ++i) dst.push_back(v[i]);
  }

  // sim/loop.py _log
  void log(double t, const Vec2 &u) {
    logs_[S_t].push_back(t);
    push(S_x_h, out_.x_h);
    push(S_x_e, out_.x_e);
    push(S_F_hm, out_.force_xy);
    logs_[S_tau_ez].push_back(out_.tau_ez);
    push(S_q, out_.q);
    push(S_dq, out_.dq);
    push(S_P1, out_.p1);
    push(S_P2, out_.p2);
    push(S_F_L, out_.cylinder_force);
    push(S_x_L, out_.piston_position);
    push(S_u, u);
    push(S_u_cmd, ctrl_.low.u_cmd);
    push(S_theta_F, ctrl_.high.theta);
    push(S_theta_q, ctrl_.middle.theta);
    push(S_theta_u, ctrl_.low.theta);
    push(S_z1a, ctrl_.high.z1a);
    push(S_z2, ctrl_.middle.z2);
    push(S_z3, ctrl_.middle.z3);
    push(S_z4, ctrl_.low.z4);
    push(S_x_m, ctrl_.x_m);
    push(S_dx_m, ctrl_.dxm_hat);
    push(S_tau_actd, ctrl_.tau_actd);
    push(S_F_Ld, ctrl_.low.F_Ld);
    if (logged(S_F_f)) push(S_F_f, out_.friction_force);
    if (logged(S_x_v)) push(S_x_v, out_.valve_position);
    ++n_logged_;
  }

  // The RK4 substeps of run_python over one control period from t with u held.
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

  void run_impl(long n) {
    long done = 0;
    while (status_ == "running" && done < n) {
      const double t = static_cast<double>(k_) * dt_;
      while (change_idx_ < changes_.size() && t >= changes_[change_idx_].first - 1e-12)
        plant_.leg = changes_[change_idx_++].second;
      try {
        if (k_ > 0) measure(t);
        const Vec2 u = ctrl_.step(meas_);
        if (k_ == 0 && plant_.hp.has_spool()) {
          // the spool starts at rest at the first command (docs/design.md §7, sim/loop.py)
          x_[10] = u[0];
          x_[11] = u[1];
          x_[12] = 0.0;
          x_[13] = 0.0;
          out_.valve_position = u;
        }
        log(t, u);
        if (k_ == n_steps_) {
          status_ = "complete";
          ++k_;
          break;
        }
        if (use_rk45_)
          rk45_.period([&](double tt, const PlantState &xx, PlantState &dx) {
                          plant_.evaluate(tt, xx, u, dx, nullptr);
                        },
                        t, x_, dt_);
        else
          rk4(t, u);
        plant_.check_state(t + dt_, x_, margin_);
      } catch (const StepFailure &e) {
        failure_ = std::make_unique<StepFailure>(e);
        // run_python reports a failure inside the period from t (t = k dt, its message's
        // time): a kinematics, observer or projection failure carries no time of its own
        if (e.kind != "state") failure_->t = t;
        status_ = (e.kind == "state") ? "diverged" : "error";
        ++k_;
        break;
      }
      ++k_;
      ++done;
      if ((k_ & 63) == 0) {
        nb::gil_scoped_acquire acquire;
        if (PyErr_CheckSignals() != 0) {
          PyErr_Clear();
          status_ = "interrupted";
        }
      }
    }
  }
};

}  // namespace exodyn
